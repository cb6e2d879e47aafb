"""HTML reports for a run (one point) or a sweep (many), from Jinja2 templates
(harness/report/templates): the throughput and error table, the charts (harness.report.charts),
and per point one row per backend — its image, |difference|, SSIM and FLIP maps with colour
scales — that zoom and pan together and flip against the ground truth (a little plain
JavaScript). Images are PNG files in report-images/ beside the page (relative paths: the folder
moves as a whole), or embedded as data URIs with single_file (one file to mail)."""
from __future__ import annotations

import base64
import hashlib
import json
from functools import lru_cache
from pathlib import Path

import numpy as np
from markupsafe import Markup, escape as E

from harness.report import charts
from harness.gt import floor as floormod
from harness.jobs import output
from harness.score.metrics import tonemap

BOX_PX = 330                   # an image viewer's width in the page (CSS px)


@lru_cache(maxsize=1)
def _env():
    import jinja2
    env = jinja2.Environment(loader=jinja2.PackageLoader("harness.report", "templates"),
                             autoescape=True, undefined=jinja2.StrictUndefined,
                             trim_blocks=True, lstrip_blocks=True)
    env.filters["num"] = _num
    return env


IMAGES_DIR = "report-images"
IMAGE_MODES = ("all", "last", "none")     # which points of a sweep show their images


class _Images:
    """Where a page's PNGs go: files named by their content in report-images/ (a render shared
    by several points is one file), or data URIs. `src` gives what an <img> points at."""

    def __init__(self, base: Path, single_file: bool):
        self.folder, self.single_file, self.used = Path(base) / IMAGES_DIR, single_file, set()

    def src(self, png: bytes | None) -> str | None:
        if png is None:
            return None
        if self.single_file:
            return "data:image/png;base64," + base64.b64encode(png).decode()
        name = hashlib.sha256(png).hexdigest()[:20] + ".png"
        if name not in self.used and not (self.folder / name).exists():
            output.write_bytes(self.folder / name, png)
        self.used.add(name)
        return f"{IMAGES_DIR}/{name}"

    def prune(self):
        """After the page is written: drop the files an earlier version of it used."""
        if self.folder.is_dir():
            for f in self.folder.iterdir():
                if f.name not in self.used:
                    f.unlink()
            if not self.used:
                self.folder.rmdir()


def _asset(name) -> Markup:
    """A file of harness/report/templates, verbatim (CSS, JS: not templates themselves)."""
    return Markup(_env().loader.get_source(_env(), name)[0])


def _num(x, spec=".4f"):
    if x is None or (isinstance(x, float) and not np.isfinite(x)):
        return Markup("&ndash;") if x is None else str(x)
    return format(x, spec) if isinstance(x, (int, float)) and not isinstance(x, bool) \
        else str(x)


# --- what differs from the defaults ---------------------------------------------------------

@lru_cache(maxsize=None)
def _defaults(backend: str) -> dict | None:
    """A backend's declared defaults, or None where it is not installed here."""
    from backends.base import load_backend
    try:
        return {k: o.default for k, o in load_backend(backend).all_options().items()}
    except Exception:          # noqa: BLE001 - an old record's backend: show every setting
        return None


def changed_settings(backend: str, settings: dict) -> dict:
    d = _defaults(backend)
    if d is None:
        return dict(settings)
    return {k: v for k, v in settings.items() if k not in d or d[k] != v}


def _label(name: str, values: dict, all_settings: dict, varying, first=()) -> str:
    """The settings named in `first` (always), the grid values that reach this backend (a key
    it has no option for does not) and its settings that differ from the defaults."""
    from harness.run.sweeps import SCENE_KEYS
    shown = {k: all_settings[k] for k in first if k in all_settings}
    shown.update({k: values[k] for k in varying if k in values and k not in shown and (
        k in SCENE_KEYS or k in all_settings or k.startswith(name + "."))})
    shown.update({k: v for k, v in changed_settings(name, all_settings).items()
                  if k not in shown})
    return ", ".join(f"{k}={v}" for k, v in shown.items())


def entry_rows(points, varying=()) -> list[dict]:
    """One flat row per (point, backend entry) with everything a table or chart needs."""
    rows = []
    for p in points:
        floor = p.get("noise_floor") or {}
        values = p.get("values") or {}
        for name, e in p["entries"].items():
            st = e.get("settings") or {}
            r = {"point": p, "backend": name, "entry": e, "status": e["status"],
                 "reason": e.get("reason", ""), "floor": floor, "values": values,
                 "scene_id": (e.get("scene") or {}).get("id") or p["scene"].get("id"),
                 "settings": st, "label": _label(name, values, st, varying),
                 "shared_from": e.get("shared_from"), "point_title": point_title(p)}
            if e["status"] == "ok":
                m = e.get("metrics") or {}
                pd = m.get("per_droplet") or {}
                c = e.get("counts") or {}
                fl = floor.get("ssim_droplets")
                r.update(frame_ms=e.get("frame_ms"), iqr=e.get("frame_ms_iqr"),
                         dps=e.get("droplets_per_s"), ssim=m.get("ssim"),
                         ssim_d=m.get("ssim_droplets"), psnr=m.get("psnr"), flip=m.get("flip"),
                         score=m.get("score"), ssim_cov=m.get("ssim_cov"),
                         ssim_covered=m.get("ssim_covered"), flip_cov=m.get("flip_cov"),
                         ratio=m.get("radiance_ratio"), pd_median=pd.get("median"),
                         pd_p90=pd.get("p90"), pd_n=pd.get("droplets"), counts=c,
                         device=e.get("device", ""), primitives=c.get("primitives"),
                         layers=c.get("layers_used"), floor_d=fl,
                         droplets=(e.get("scene") or {}).get("droplets", c.get("droplets")),
                         below_floor=fl is not None and m.get("ssim_droplets") is not None
                         and m["ssim_droplets"] >= fl,
                         unconverged=not (p.get("gt_status") or {}).get("converged", True))
            rows.append(r)
    return rows


SCORE_TEXT = Markup(
    "<p><b>Read the droplet score first.</b> It is the coverage-weighted droplet SSIM S (the "
    "SSIM map averaged with the ground truth's droplet coverage as weights) normalised as "
    "(S &minus; S<sub>null</sub>) / (S<sub>floor</sub> &minus; S<sub>null</sub>): 0 = no "
    "better than an image with no droplets, 1 = as good as the reference can tell; not "
    "clipped (below 0 is worse than drawing nothing, above 1 is inside the reference's "
    "noise). S<sub>null</sub> scores the scene rendered without droplets; S<sub>floor</sub> is "
    "the reference's own predicted score against the truth (from the spread of its shards or "
    "seeds). Beside it: the raw S, SSIM over pixels droplets cover at least half of, "
    "coverage-weighted FLIP (lower is better), droplet radiance GL/GT, and the per-droplet "
    "error: each visible droplet's added luminance over its footprint (image minus the null "
    "image) against the reference's, median and 90th percentile of the relative error (the "
    "null image scores 1). Frame SSIM, the dilated-region SSIM (grey: at or above the "
    "reference's own half-against-half floor), PSNR and FLIP are the whole-image figures.</p>")


def _table(rows) -> dict:
    """The rows, and the device once when every ok row shares it (else a column)."""
    devices = {r["device"] for r in rows if r["status"] == "ok"}
    return {"rows": rows, "device": devices.pop() if len(devices) == 1 else None}


def _baselines(points) -> list[dict]:
    """The two ends every droplet score is normalised between, per point."""
    out = []
    for p in points:
        nl, fl = p.get("null") or {}, p.get("floor") or {}
        if not nl and not fl:
            continue
        room = (None if fl.get("ssim_cov") is None or nl.get("ssim_cov") is None
                else fl["ssim_cov"] - nl["ssim_cov"])
        out.append({"title": point_title(p), "room": room,
                    "low": room is not None and room < 0.05,
                    "cells": [d.get(m) for m in ("ssim_cov", "ssim_covered", "flip_cov")
                              for d in (nl, fl)],
                    "null_pd": (nl.get("per_droplet") or {}).get("median")})
    return out


def _bins(rows) -> dict:
    from harness.score.droplet_metrics import BIN_NAMES
    sel = [r for r in rows if r["status"] == "ok" and r.get("pd_n")]
    return {"names": BIN_NAMES, "rows": [
        {"backend": r["backend"], "point": point_title(r["point"]),
         "cells": [r["entry"]["metrics"]["per_droplet"]["bins"][b] for b in BIN_NAMES]}
        for r in sel]}


def _culling(rows, varying) -> list[dict]:
    out = []
    for r in rows:
        passes = r.get("counts", {}).get("culling_passes") if r["status"] == "ok" else None
        if passes and "culling" in r["settings"]:
            label = _label(r["backend"], r["values"], r["settings"], varying,
                           first=("culling", "peel_layers", "small_px"))   # they decide it
            out.append({"backend": r["backend"], "label": label, "frame_ms": r["frame_ms"],
                        "passes": "; ".join(f"{q['name']}: {q['kept']} / {q['culled']}"
                                            for q in passes)})
    return out


def _split(points) -> dict | None:
    from harness.run.evaluate import SPLIT_PARTS
    bars = []
    for p in points:
        for name, parts in ((p.get("error_split") or {}).get("entries") or {}).items():
            # a point scored before a part existed has none (None: shown as a dash)
            parts = {"total": parts["total"], **{k: parts.get(k) for k in SPLIT_PARTS}}
            bars.append((f"{name} @ {point_title(p)}" if len(points) > 1 else name, parts))
    if not bars:
        why = [p["error_split"]["why_not"] for p in points
               if (p.get("error_split") or {}).get("why_not")]
        return {"why_not": why[0]} if why else None
    refs = next(p["error_split"]["references"] for p in points
                if (p.get("error_split") or {}).get("entries"))
    return {"chart": charts.error_split(bars), "parts": SPLIT_PARTS,
            "labels": charts.SPLIT_LABELS, "rows": [{"label": b, "parts": v} for b, v in bars],
            "references": ", ".join(f"{k}: {v}" for k, v in refs.items())}


def gt_sentence(p) -> Markup:
    """What the reference is and whether it converged, in one paragraph."""
    floor, st = p.get("noise_floor") or {}, p.get("gt_status")
    title = f"{E(point_title(p))}: " if p.get("values") else ""
    if st is None:
        return Markup(f"{title}no ground truth: errors are not measured.")
    used = st.get("estimator_used", st.get("estimator"))
    how = (f"median-of-means of {st.get('shards')} shards (biased, firefly-robust; its "
           f"droplet radiance is {100 * st['mom_bias']:+.1f} % off the mean)"
           if used == "mom" and st.get("mom_bias") is not None else
           f"median-of-means of {st.get('shards')} shards (biased, firefly-robust)"
           if used == "mom" else
           f"mean of {st.get('shards')} shards" if st["mode"] == "converge"
           else "one render; floor from a second seed")
    took = f", {st['seconds']:.0f} s" if st.get("seconds") is not None else ""
    took += {"nee": ", the sun through each droplet found per order (sun = nee)",
             "pathtraced": ", the sun met by chance (sun = pathtraced)"}.get(st.get("sun"), "")
    state = ("converged" if st["converged"] else
             '<b class=bad>NOT converged</b> (errors near its floor measure its noise)')
    note = f" <b class=bad>{E(st['estimator_note'])}</b>." if st.get("estimator_note") else ""
    if (p.get("floor") or {}).get("converges") is False:
        note += f" <b class=bad>{E(floormod.NOT_CONVERGING)}.</b>"
    return Markup(f"{title}Ground truth: {st.get('spp')} spp, {how}{took}.{note} Noise floor "
                  f"(half against half) SSIM frame {_num(floor.get('ssim'))}, droplet region "
                  f"{_num(floor.get('ssim_droplets'))} against the target "
                  f"{_num(st.get('target'), '.3g')}: {state}.")


def point_title(p) -> str:
    v = p.get("values") or {}
    return ", ".join(f"{k}={v[k]}" for k in sorted(v)) or p["scene"].get("id", "")


# --- images and their maps ------------------------------------------------------------------

def _colour_png(values, cmap, lo, hi, curve=lambda t: t) -> bytes:
    """A map through a 256-colour map as a palette PNG (about half an RGB one's size)."""
    import io
    from matplotlib import colormaps
    from PIL import Image
    t = curve(np.clip((np.asarray(values, np.float64) - lo) / (hi - lo), 0, 1))
    cm = colormaps[cmap].resampled(256)
    img = Image.fromarray(np.clip(t * 256, 0, 255).astype(np.uint8))    # cm's own indexing
    img.putpalette((cm(np.arange(256))[:, :3] * 255 + 0.5).astype(np.uint8).ravel().tolist())
    buf = io.BytesIO()
    img.save(buf, format="PNG", optimize=True)
    return buf.getvalue()


def _colour_bar(cmap, lo, hi, ticks, curve=lambda t: t) -> dict:
    """A CSS gradient of the colour map and tick positions (%) for the given values."""
    from matplotlib import colormaps
    cm = colormaps[cmap]
    stops = ", ".join(f"rgb({', '.join(str(int(255 * c)) for c in cm(t)[:3])}) {100 * t:.0f}%"
                      for t in np.linspace(0, 1, 11))
    return {"gradient": f"linear-gradient(to right, {stops})",
            "ticks": [(round(100 * curve((v - lo) / (hi - lo)), 1), f"{v:g}") for v in ticks]}


def _picture(pics: _Images, png: bytes, shape) -> dict:
    return {"src": pics.src(png), "w": int(shape[1]), "h": int(shape[0])}


def _nice_ceiling(x: float) -> float:
    """The smallest of 1, 2, 5 x 10^k at or above x."""
    k = 10 ** np.floor(np.log10(max(x, 1e-6)))
    return float(next(m * k for m in (1, 2, 5, 10) if m * k >= x))


SQRT = np.sqrt                 # 1 - SSIM is mostly small: a square-root scale shows it


def _point_images(point, base: Path, gt_id: str, is_open: bool, pics: _Images | None) -> dict:
    """A point's image rows; with pics None, only where its frames are (left out of the page)."""
    out = {"title": point_title(point), "open": is_open, "gt_id": gt_id, "gt": None, "rows": [],
           "dir": point.get("dir", "."), "left_out": pics is None}
    if pics is None:
        return out
    pdir = Path(base) / point.get("dir", ".")
    gts = [g for g in point.get("gt_entries", []) if g["status"] == "ok"]
    gt_img = np.load(pdir / gts[0]["dir"] / "image.npy") if gts else None
    if gt_img is not None:
        g = gts[0]
        shards = (f", {g['shards']} shards ({g.get('cached_shards', 0)} from the cache)"
                  if g.get("shards") else "")
        out["gt"] = {"image": _picture(pics, output.png_bytes(tonemap(gt_img)), gt_img.shape),
                     "caption": f"{g.get('device', '')}, {g['settings'].get('spp')} spp"
                                f"{shards}{', cached' if g.get('cache_hit') else ''}"}
    loaded = {}
    for name, e in point["entries"].items():
        if e["status"] == "ok" and (pdir / e["dir"] / "image.npy").exists():
            loaded[name] = (pdir / e["dir"], e, np.load(pdir / e["dir"] / "image.npy"))
    diffs = {n: np.abs(tonemap(img) - tonemap(gt_img)).mean(axis=-1)
             for n, (_, _, img) in loaded.items()
             if gt_img is not None and img.shape == gt_img.shape}
    dmax = _nice_ceiling(max([float(np.percentile(d, 99.5)) for d in diffs.values()] + [0.02]))
    for name, (d, e, img) in loaded.items():
        m = e.get("metrics") or {}
        stages = ", ".join(f"{k} {v:.1f}" for k, v in e.get("stages_ms", {}).items())
        maps = []
        if name in diffs:
            maps.append({"name": "|difference|", "caption": f"scale 0 to {dmax:g}",
                         "image": _picture(pics, _colour_png(diffs[name], "viridis", 0, dmax),
                                           img.shape),
                         "bar": _colour_bar("viridis", 0, dmax, (0, dmax / 2, dmax))})
        if (d / "ssim_map.npy").exists():
            maps.append({"name": "1 − SSIM", "caption": f"SSIM {_num(m.get('ssim'))}, "
                         f"droplet region {_num(m.get('ssim_droplets'))}",
                         "image": _picture(pics, _colour_png(1 - np.load(d / "ssim_map.npy"),
                                                             "magma", 0, 1, SQRT), img.shape),
                         "bar": _colour_bar("magma", 0, 1, (0, 0.01, 0.1, 0.3, 0.6, 1), SQRT)})
        if (d / "flip_map.npy").exists():
            maps.append({"name": "FLIP", "caption": f"mean {_num(m.get('flip'))}",
                         "image": _picture(pics, _colour_png(np.load(d / "flip_map.npy"),
                                                             "magma", 0, 1), img.shape),
                         "bar": _colour_bar("magma", 0, 1, (0, 0.25, 0.5, 0.75, 1))})
        out["rows"].append({"backend": name, "maps": maps,
                            "caption": f"{_num(e.get('frame_ms'), '.1f')} ms; stages (ms): "
                                       f"{stages}",
                            "image": _picture(pics, output.png_bytes(tonemap(img)), img.shape)})
    return out


# --- pages -----------------------------------------------------------------------------------

def _shown(images: str, i: int, n: int) -> bool:
    return images == "all" or (images == "last" and i == n - 1)


def _render(title: str, summary: dict, points: list, pics: _Images, images: str,
            grid=None) -> str:
    varying = sorted(grid or {})
    rows = entry_rows(points, varying)
    key = "score" if any(r.get("score") is not None for r in rows) else "ssim_d"
    unconv = sum(not (p.get("gt_status") or {}).get("converged", True) for p in points)
    scaling, split = charts.scaling(rows), _split(points)
    if split and "chart" in split:
        split["chart"] = pics.src(split["chart"])
    n = len(points)
    ctx = {"title": title, "css": _asset("report.css"), "js": _asset("report.js"),
           "scene": summary["scene"], "machine": summary["machine"],
           "source": summary.get("source"), "grid": grid, "n_points": n,
           "unconverged": unconv, "score_text": SCORE_TEXT, "table": _table(rows),
           "baselines": _baselines(points), "bins": _bins(rows),
           "gt_sentences": [gt_sentence(p) for p in points],
           "charts": {"speed": pics.src(charts.speed_error(rows, key)),
                      "scaling": pics.src(scaling[0]) if scaling else None,
                      "culling": pics.src(charts.culling_speedup(rows, varying)),
                      "bins": pics.src(charts.radius_bins(rows))},
           "culling": _culling(rows, varying), "split": split, "box": BOX_PX,
           "images_mode": images,
           "images": [_point_images(p, pics.folder.parent, f"gt-{i}", i == n - 1,
                                    pics if _shown(images, i, n) else None)
                      for i, p in enumerate(points)]}
    return _env().get_template("report.html.j2").render(ctx)


def _write(folder: Path, title: str, summary: dict, points: list, images: str,
           single_file: bool, grid=None) -> Path:
    """report.html after its image files (so the page never points at a missing one); then
    the files an earlier page used and this one does not are removed."""
    if images not in IMAGE_MODES:
        from scenes import InputError
        raise InputError("images", f"must be one of {', '.join(IMAGE_MODES)}, got {images!r}")
    pics = _Images(folder, single_file)
    path = Path(folder) / "report.html"
    output.write_text(path, _render(title, summary, points, pics, images, grid))
    pics.prune()
    return path


def write_run(run_dir: Path, summary: dict, images="all", single_file=False) -> Path:
    return _write(Path(run_dir), f"dropbench run: {summary['scene']['name']}", summary,
                  [summary["point"]], images, single_file)


def write_sweep(sweep_dir: Path, summary: dict, images="last", single_file=False) -> Path:
    return _write(Path(sweep_dir), f"dropbench sweep: {summary['scene']['name']}", summary,
                  summary["points"], images, single_file, summary["grid"])


def read_summary(folder: Path, names=("sweep.json", "summary.json")) -> tuple[str, dict]:
    """(file name, content) of a run or sweep folder's record; bad input is an InputError."""
    from scenes import InputError
    folder = Path(folder)
    if not folder.is_dir():
        raise InputError("folder", f"no such run or sweep folder: {folder}")
    for name in names:
        f = folder / name
        if f.exists():
            try:
                doc = json.loads(f.read_text())
            except (OSError, ValueError) as e:
                raise InputError("folder", f"{f} is damaged ({e}); re-run to rewrite it") \
                    from None
            if not isinstance(doc, dict):
                raise InputError("folder", f"{f} is not a dropbench record")
            return name, doc
    raise InputError("folder", f"{folder} holds no {' or '.join(names)}")


def rebuild(run_dir: Path, images: str | None = None, single_file=False) -> Path:
    """images None: the page's default (all of a run, the last point of a sweep)."""
    from scenes import InputError
    from harness.report import results_csv
    name, doc = read_summary(run_dir)
    write = write_sweep if name == "sweep.json" else write_run
    opts = {"single_file": single_file, **({"images": images} if images else {})}
    try:
        results_csv.write(Path(run_dir) / "results.csv",
                          doc["points"] if name == "sweep.json" else [doc["point"]])
        return write(Path(run_dir), doc, **opts)
    except (KeyError, TypeError, AttributeError, IndexError, FileNotFoundError,
            ValueError) as e:
        raise InputError("folder", f"{Path(run_dir) / name} is incomplete or damaged "
                         f"({type(e).__name__}: {e}); re-run to rewrite it") from None
