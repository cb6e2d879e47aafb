"""`dropbench compare A B`: two images (.npy linear or .png sRGB), two render folders
(run.json + image.npy), two run or sweep-point folders (summary.json, point.json), or two
sweeps (sweep.json, matched point by point): the metric table (A against B as the reference)
and the ratio A/B of every timing; for sweeps also each backend's geometric-mean frame-time
ratio over the points both hold."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from scenes import InputError
from harness.score import metrics
from harness.score.images import read_linear


def _renders(path: Path) -> dict:
    """backend -> render folder, for a render, run or sweep-point folder."""
    if (path / "run.json").exists():
        r = _json(path / "run.json")
        return {r.get("backend", path.name): path}
    from harness.report.page import read_summary
    name, s = read_summary(path, ("summary.json", "point.json"))
    point, pdir = (s["point"], path / s["point"].get("dir", ".")) if name == "summary.json" \
        else (s, path)
    try:
        return {n: pdir / e["dir"] for n, e in point["entries"].items() if e["status"] == "ok"}
    except (KeyError, TypeError, AttributeError):
        raise InputError("compare", f"{path / name} is damaged; re-run to rewrite it") from None


def _sweep_points(path: Path) -> dict | None:
    """point folder name -> folder, for a sweep folder; None for anything else."""
    if not (path / "sweep.json").exists():
        return None
    doc = _json(path / "sweep.json")
    try:
        return {Path(p["dir"]).name: path / p["dir"] for p in doc["points"]}
    except (KeyError, TypeError):
        raise InputError("compare", f"{path / 'sweep.json'} is damaged; re-run to rewrite "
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
    sa, sb = _sweep_points(pa), _sweep_points(pb)
    if (sa is None) != (sb is None):
        raise InputError("compare", "compare a sweep with a sweep (or a point folder with "
                         f"a point folder): {pa if sa is not None else pb} is a sweep")
    if sa is not None:
        return _compare_sweeps(pa, pb, sa, sb)
    return {"a": str(pa), "b": str(pb), "pairs": _pairs(_renders(pa), _renders(pb))}


def _pairs(ra: dict, rb: dict) -> dict:
    common = sorted(set(ra) & set(rb))
    if not common and len(ra) == len(rb) == 1:
        common = [(next(iter(ra)), next(iter(rb)))]
    pairs = {}
    for c in common:
        ka, kb = c if isinstance(c, tuple) else (c, c)
        pairs[ka if ka == kb else f"{ka} vs {kb}"] = _pair(ra[ka], rb[kb])
    if not pairs:
        raise InputError("compare", "the two folders share no backend")
    return pairs


def _compare_sweeps(pa, pb, sa: dict, sb: dict) -> dict:
    common = [k for k in sa if k in sb]
    if not common:
        raise InputError("compare", f"the sweeps share no point (A: {', '.join(sa)}; B: "
                         f"{', '.join(sb)})")
    points, ratios = {}, {}
    for k in common:
        try:
            points[k] = _pairs(_renders(sa[k]), _renders(sb[k]))
        except InputError:          # no backend finished in both: say so, go on
            points[k] = {}
        for name, p in points[k].items():
            if "frame_ms" in p["ratios"]:
                ratios.setdefault(name, []).append(p["ratios"]["frame_ms"])
    summary = {n: {"points": len(r), "frame_ms_geomean_ratio": float(np.exp(np.mean(np.log(r)))),
                   "min_ssim": min(points[k][n]["metrics"]["ssim"] for k in common
                                   if n in points[k])}
               for n, r in ratios.items()}
    return {"a": str(pa), "b": str(pb), "points": points, "backends": summary,
            "only_in_a": [k for k in sa if k not in sb], "only_in_b": [k for k in sb if k not in sa]}


def format_comparison(res: dict) -> str:
    def m(d):
        f = lambda x, s=".4f": "n/a" if x is None else format(x, s)   # noqa: E731
        return (f"SSIM {f(d['ssim'])}  SSIM droplets {f(d['ssim_droplets'])}  "
                f"PSNR {f(d['psnr'], '.2f')} dB  FLIP {f(d['flip'])}")
    if "images" in res:
        return f"{res['images'][0]} vs {res['images'][1]}: {m(res['metrics'])}"
    lines = [f"A = {res['a']}, B = {res['b']} (B is the reference)"]

    def pairs(ps, indent=""):
        for name, p in ps.items():
            lines.append(f"{indent}{name}: {m(p['metrics'])}")
            for k, v in p["ratios"].items():
                lines.append(f"{indent}    {k:24s} A/B = {v:.3f}")
            if p.get("warning"):
                lines.append(f"{indent}    warning: {p['warning']}")
    if "pairs" in res:
        pairs(res["pairs"])
        return "\n".join(lines)
    for k, ps in res["points"].items():
        lines.append(f"point {k}:" + ("" if ps else " no backend finished in both"))
        pairs(ps, "  ")
    for n, b in res["backends"].items():
        lines.append(f"{n}: frame time A/B {b['frame_ms_geomean_ratio']:.3f} (geometric mean "
                     f"over {b['points']} points), lowest SSIM {b['min_ssim']:.4f}")
    for side in ("a", "b"):
        if res[f"only_in_{side}"]:
            lines.append(f"only in {side.upper()}: {', '.join(res[f'only_in_{side}'])}")
    return "\n".join(lines)
