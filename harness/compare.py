"""`dropbench compare A B`: two images (.npy linear or .png sRGB), two render folders
(run.json + image.npy), or two run folders (summary.json): the metric table (A against B as
the reference) and, for runs, the ratio A/B of every timing."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from scenes import InputError
from . import metrics
from .images import read_linear


def _renders(path: Path) -> dict:
    """backend -> render folder, for a render folder or a run folder."""
    if (path / "run.json").exists():
        r = _json(path / "run.json")
        return {r.get("backend", path.name): path}
    from .report import read_summary
    _, s = read_summary(path, ("summary.json",))
    try:
        pdir = path / s["point"].get("dir", ".")
        return {n: pdir / e["dir"] for n, e in s["point"]["entries"].items()
                if e["status"] == "ok"}
    except (KeyError, TypeError, AttributeError):
        raise InputError("compare", f"{path / 'summary.json'} is damaged; re-run to rewrite "
                         "it") from None


def _json(f: Path) -> dict:
    try:
        doc = json.loads(f.read_text())
    except (OSError, ValueError) as e:
        raise InputError("compare", f"{f} is damaged ({e})") from None
    if not isinstance(doc, dict):
        raise InputError("compare", f"{f} is not a dropbench record")
    return doc


def _pair(ra: Path, rb: Path) -> dict:
    a, b = _json(ra / "run.json"), _json(rb / "run.json")
    if a["scene"]["resolution"] != b["scene"]["resolution"]:
        raise InputError("compare", f"resolutions differ: {a['scene']['resolution']} vs "
                         f"{b['scene']['resolution']}")
    mask = None
    for d in (rb, ra):
        if (d / "coverage.npy").exists():
            mask = metrics.droplet_mask(np.load(d / "coverage.npy"))
            break
    out = {"metrics": metrics.compare(np.load(ra / "image.npy"), np.load(rb / "image.npy"), mask),
           "devices": [a.get("device"), b.get("device")], "ratios": {}}
    if a.get("device") != b.get("device"):
        out["warning"] = "different devices: timing ratios compare machines, not code"
    if a.get("frame_ms") and b.get("frame_ms"):
        out["ratios"]["frame_ms"] = a["frame_ms"] / b["frame_ms"]
        for k in sorted(set(a.get("stages_ms", {})) & set(b.get("stages_ms", {}))):
            if b["stages_ms"][k] > 0:
                out["ratios"][f"stage:{k}"] = a["stages_ms"][k] / b["stages_ms"][k]
    return out


def compare_paths(a, b) -> dict:
    pa, pb = Path(a), Path(b)
    for p in (pa, pb):
        if not p.exists():
            raise InputError("compare", f"no such file or folder: {p}")
    if pa.is_file() and pb.is_file():
        ia, ib = read_linear(pa, "compare"), read_linear(pb, "compare")
        if ia.shape != ib.shape:
            raise InputError("compare", f"image shapes differ: {ia.shape} vs {ib.shape}")
        return {"images": [str(pa), str(pb)], "metrics": metrics.compare(ia, ib)}
    ra, rb = _renders(pa), _renders(pb)
    common = sorted(set(ra) & set(rb))
    if not common and len(ra) == len(rb) == 1:
        common = [(next(iter(ra)), next(iter(rb)))]
    pairs = {}
    for c in common:
        ka, kb = c if isinstance(c, tuple) else (c, c)
        pairs[ka if ka == kb else f"{ka} vs {kb}"] = _pair(ra[ka], rb[kb])
    if not pairs:
        raise InputError("compare", "the two folders share no backend")
    return {"a": str(pa), "b": str(pb), "pairs": pairs}


def format_comparison(res: dict) -> str:
    def m(d):
        f = lambda x, s=".4f": "n/a" if x is None else format(x, s)   # noqa: E731
        return (f"SSIM {f(d['ssim'])}  SSIM droplets {f(d['ssim_droplets'])}  "
                f"PSNR {f(d['psnr'], '.2f')} dB  FLIP {f(d['flip'])}")
    if "images" in res:
        return f"{res['images'][0]} vs {res['images'][1]}: {m(res['metrics'])}"
    lines = [f"A = {res['a']}, B = {res['b']} (B is the reference)"]
    for name, p in res["pairs"].items():
        lines.append(f"{name}: {m(p['metrics'])}")
        for k, v in p["ratios"].items():
            lines.append(f"    {k:24s} A/B = {v:.3f}")
        if p.get("warning"):
            lines.append(f"    warning: {p['warning']}")
    return "\n".join(lines)
