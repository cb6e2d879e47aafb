"""Self-contained HTML reports (images embedded as data URIs, opens offline) for a run (one
point) or a sweep (many): throughput and error tables, images beside the ground truth with
SSIM maps, the speed-vs-error plot with its Pareto front, the culling comparison and the
error split."""
from __future__ import annotations

import base64
import html
import io
import json
from pathlib import Path

import numpy as np

from . import output
from .metrics import tonemap

E = html.escape


def _data_uri(png: bytes) -> str:
    return "data:image/png;base64," + base64.b64encode(png).decode()


def _png(arr: np.ndarray) -> bytes:
    from PIL import Image
    buf = io.BytesIO()
    Image.fromarray((np.clip(arr, 0, 1) * 255 + 0.5).astype(np.uint8)).save(buf, format="PNG")
    return buf.getvalue()


def _img_tag(png: bytes, alt: str) -> str:
    return f'<img alt="{E(alt)}" src="{_data_uri(png)}">'


def _ssim_map_png(smap: np.ndarray) -> bytes:
    from matplotlib import colormaps
    rgb = colormaps["magma"](np.clip(1 - smap, 0, 1) ** 0.5)[..., :3]   # bright = large error
    return _png(rgb)


def _f(x, spec=".4f"):
    if x is None:
        return "&ndash;"
    return format(x, spec) if isinstance(x, (int, float)) else E(str(x))


def _settings_label(st: dict, varying=None) -> str:
    keys = varying if varying is not None else sorted(st)
    return ", ".join(f"{k}={st[k]}" for k in keys if k in st)


CSS = """body{font-family:sans-serif;margin:2em;max-width:1500px;color:#222}
table{border-collapse:collapse;margin:0.5em 0}td,th{border:1px solid #ccc;padding:3px 7px;
text-align:right;font-size:90%}td.l,th.l{text-align:left}.bad{color:#b00}.below{color:#777}
figure{display:inline-block;margin:0 1em 1em 0;vertical-align:top}
figure img{width:480px;image-rendering:pixelated}figcaption{font-size:85%;max-width:480px}
.plot img{width:720px}"""


def _entry_rows(points) -> list[dict]:
    """Flatten (point, backend entry) pairs with everything a table or plot needs."""
    rows = []
    for p in points:
        floor = (p.get("noise_floor") or {})
        for name, e in p["entries"].items():
            r = {"point": p, "backend": name, "entry": e, "status": e["status"],
                 "floor": floor}
            if e["status"] == "ok":
                m = e.get("metrics", {})
                r.update(frame_ms=e.get("frame_ms"), iqr=e.get("frame_ms_iqr"),
                         dps=e.get("droplets_per_s"), ssim=m.get("ssim"),
                         ssim_d=m.get("ssim_droplets"), psnr=m.get("psnr"), flip=m.get("flip"),
                         counts=e.get("counts", {}), settings=e.get("settings", {}),
                         device=e.get("device", ""))
            rows.append(r)
    return rows


def _table(rows, varying) -> str:
    head = ("<tr><th class=l>backend</th><th class=l>settings</th><th>droplets</th>"
            "<th>frame ms (median)</th><th>IQR</th><th>droplets/s</th><th>SSIM frame</th>"
            "<th>SSIM droplets</th><th>PSNR dB</th><th>FLIP</th><th>GT floor (droplets)</th>"
            "<th>primitives</th><th>layers</th><th class=l>device</th></tr>")
    body = []
    for r in rows:
        pt = r["point"]
        n = (r["entry"].get("scene") or {}).get("droplets")
        if r["status"] != "ok":
            body.append(f"<tr><td class=l>{E(r['backend'])}</td><td class=\"l bad\" "
                        f"colspan=13>{E(r['status'])}: {E(r['entry'].get('reason', ''))}"
                        "</td></tr>")
            continue
        fl = r["floor"].get("ssim_droplets")
        below = fl is not None and r["ssim_d"] is not None and r["ssim_d"] >= fl
        cls = ' class="below" title="within the GT noise floor"' if below else ""
        unconv = not (pt.get("gt_status") or {}).get("converged", True)
        fl_cell = f"{_f(fl)}{' (not converged)' if unconv else ''}"
        c = r["counts"]
        label = _settings_label({**pt.get("values", {}), **r["settings"]}, varying)
        body.append(
            f"<tr><td class=l>{E(r['backend'])}</td><td class=l>{E(label)}</td>"
            f"<td>{E(str(n if n is not None else c.get('droplets', '')))}</td>"
            f"<td>{_f(r['frame_ms'], '.1f')}</td><td>{_f(r['iqr'], '.1f')}</td>"
            f"<td>{_f(r['dps'], '.3g')}</td><td>{_f(r['ssim'])}</td>"
            f"<td{cls}>{_f(r['ssim_d'])}</td><td>{_f(r['psnr'], '.2f')}</td>"
            f"<td>{_f(r['flip'])}</td><td>{fl_cell}</td><td>{_f(c.get('primitives'), 'd')}</td>"
            f"<td>{_f(c.get('layers_used'), 'd')}</td><td class=l>{E(r['device'])}</td></tr>")
    return f"<table>{head}{''.join(body)}</table>"


def pareto(points_xy):
    """Indices of the points no other point beats on both (lower x, higher y)."""
    idx = sorted(range(len(points_xy)), key=lambda i: (points_xy[i][0], -points_xy[i][1]))
    front, best = [], -np.inf
    for i in idx:
        if points_xy[i][1] > best:
            front.append(i)
            best = points_xy[i][1]
    return front


def _plot(rows) -> str:
    pts = [r for r in rows if r["status"] == "ok" and r.get("ssim_d") is not None
           and r.get("frame_ms")]
    if not pts:
        return "<p>No speed-vs-error plot: no entry has both a frame time and a GT metric.</p>"
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(8, 4.5), dpi=100)
    for b in sorted({r["backend"] for r in pts}):
        sel = [r for r in pts if r["backend"] == b]
        ax.scatter([r["frame_ms"] for r in sel], [r["ssim_d"] for r in sel], label=b, s=28)
    xy = [(r["frame_ms"], r["ssim_d"]) for r in pts]
    front = pareto(xy)
    ax.plot([xy[i][0] for i in front], [xy[i][1] for i in front], "k--", lw=1,
            label="Pareto front")
    floors = [r["floor"].get("ssim_droplets") for r in pts if r["floor"].get("ssim_droplets")]
    if floors:
        ax.axhline(float(np.median(floors)), color="gray", lw=1, ls=":",
                   label="GT noise floor (median)")
    ax.set_xscale("log")
    ax.margins(x=0.15, y=0.15)
    ax.set_xlabel("frame time, ms (median)")
    ax.set_ylabel("droplet-region SSIM vs ground truth")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    plt.close(fig)
    return f'<div class=plot>{_img_tag(buf.getvalue(), "speed vs error")}</div>'


def _culling(rows) -> str:
    sel = [r for r in rows if r["status"] == "ok" and "culling" in r.get("settings", {})
           and r["counts"].get("culling_passes")]
    if not sel:
        return ""
    out = ["<h2>Culling</h2><table><tr><th class=l>backend</th><th class=l>settings</th>"
           "<th>frame ms</th><th class=l>kept / culled per pass</th></tr>"]
    for r in sel:
        passes = "; ".join(f"{p['name']}: {p['kept']} / {p['culled']}"
                           for p in r["counts"]["culling_passes"])
        out.append(f"<tr><td class=l>{E(r['backend'])}</td><td class=l>"
                   f"{E(_settings_label(r['settings'], ['culling', 'peel_layers', 'small_px']))}"
                   f"</td><td>{_f(r['frame_ms'], '.1f')}</td><td class=l>{E(passes)}</td></tr>")
    return "".join(out) + "</table>"


def _error_split(points) -> str:
    out = []
    for p in points:
        split = p.get("error_split")
        if split:
            out.append(f"<tr><td class=l>{E(point_title(p))}</td>"
                       + "".join(f"<td>{_f(split.get(k))}</td>"
                                 for k in ("tessellation", "model", "noise")) + "</tr>")
    if not out:
        return ""
    return ("<h2>Error split (1 - droplet SSIM)</h2><table><tr><th class=l>point</th>"
            "<th>tessellation (gl-tess vs gl-impostor)</th><th>model (gl-impostor vs GT)"
            "</th><th>GT noise (seed vs seed)</th></tr>" + "".join(out) + "</table>")


def gt_sentence(p) -> str:
    """What the reference is and whether it converged, in one paragraph."""
    floor, st = p.get("noise_floor") or {}, p.get("gt_status")
    if st is None:
        return "<p>No ground truth: errors are not measured.</p>"
    how = (f"median-of-means of {st.get('shards')} shards (biased, firefly-robust)"
           if st.get("estimator") == "mom" else
           f"mean of {st.get('shards')} shards" if st["mode"] == "converge"
           else "one render; floor from a second seed")
    took = f", {st['seconds']:.0f} s" if st.get("seconds") is not None else ""
    state = ("converged" if st["converged"] else
             '<b class=bad>NOT converged</b> (errors near its floor measure its noise)')
    return (f"<p>Ground truth: {st.get('spp')} spp, {how}{took}. Noise floor SSIM frame "
            f"{_f(floor.get('ssim'))}, droplets {_f(floor.get('ssim_droplets'))} against the "
            f"target {_f(st.get('target'), '.3g')}: {state}.</p>")


def point_title(p) -> str:
    v = p.get("values") or {}
    return ", ".join(f"{k}={v[k]}" for k in sorted(v)) or p["scene"].get("id", "")


def _images(point, base: Path) -> str:
    """base: the folder that holds the point's folder (point['dir'] is relative to it)."""
    figs = []
    pdir = Path(base) / point.get("dir", ".")
    gts = [g for g in point.get("gt_entries", []) if g["status"] == "ok"]
    if gts:
        img = np.load(pdir / gts[0]["dir"] / "image.npy")
        figs.append(f"<figure>{_img_tag(_png(tonemap(img)), 'ground truth')}<figcaption>"
                    f"<b>ground truth</b> ({E(gts[0].get('device', ''))}, "
                    f"spp {gts[0]['settings'].get('spp')}"
                    f"{', %d shards' % gts[0]['shards'] if gts[0].get('shards') else ''}"
                    f"{', cached' if gts[0].get('cache_hit') else ''})</figcaption></figure>")
    for name, e in point["entries"].items():
        if e["status"] != "ok":
            continue
        d = pdir / e["dir"]
        img = np.load(d / "image.npy")
        stages = ", ".join(f"{k} {v:.1f}" for k, v in e.get("stages_ms", {}).items())
        figs.append(f"<figure>{_img_tag(_png(tonemap(img)), name)}<figcaption><b>{E(name)}"
                    f"</b> &mdash; stage medians (ms): {E(stages)}</figcaption></figure>")
        if (d / "ssim_map.npy").exists():
            m = e.get("metrics", {})
            figs.append(f"<figure>{_img_tag(_ssim_map_png(np.load(d / 'ssim_map.npy')), name)}"
                        f"<figcaption>{E(name)}: 1 - SSIM map (bright = error); SSIM "
                        f"{_f(m.get('ssim'))}, droplets {_f(m.get('ssim_droplets'))}"
                        "</figcaption></figure>")
    return "".join(figs)


def _page(title, intro, sections) -> str:
    return (f"<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"><title>"
            f"{E(title)}</title><style>{CSS}</style></head><body><h1>{E(title)}</h1>{intro}"
            + "".join(sections) + "</body></html>\n")


def _intro(summary) -> str:
    sc, m = summary["scene"], summary["machine"]
    return (f"<p>Scene <code>{E(sc['id'])}</code>: {sc['droplets']} droplets, "
            f"{sc['resolution'][0]}&times;{sc['resolution'][1]} px. Machine: {E(m['cpu'])}, "
            f"{m['cores']} cores, {m['memory_gib']} GiB. Every speed figure holds for its "
            "device only. SSIM is computed on one tone map (exposure 1, sRGB) over the full "
            "frame and over the droplet region (pixels droplets cover, dilated 2 px); a grey "
            "droplet SSIM is at or above the ground truth's own noise floor (two seeds, or two "
            "halves of its shards): an error below what the reference can resolve.</p>")


def write_run(run_dir: Path, summary: dict) -> Path:
    p = summary["point"]
    rows = _entry_rows([p])
    sections = ["<h2>Throughput and error</h2>", _table(rows, None), gt_sentence(p),
                "<h2>Speed against error</h2>", _plot(rows), _culling(rows), _error_split([p]),
                "<h2>Images</h2><p>Tone-mapped linear RGB.</p>", _images(p, run_dir)]
    path = Path(run_dir) / "report.html"
    output.write_text(path, _page(f"dropbench run: {summary['scene']['name']}",
                                  _intro(summary), sections))
    return path


def write_sweep(sweep_dir: Path, summary: dict) -> Path:
    points = summary["points"]
    rows = _entry_rows(points)
    varying = sorted(summary["grid"])
    unconv = sum(not (p.get("gt_status") or {}).get("converged", True) for p in points)
    note = (f" <b class=bad>{unconv} of them have a ground truth that did NOT converge</b> "
            "(floor below its target, marked in the table)." if unconv else "")
    sections = [f"<p>Grid: {E(json.dumps(summary['grid']))}; {len(points)} points.{note}</p>",
                "<h2>Speed against error</h2>", _plot(rows), "<h2>All points</h2>",
                _table(rows, varying), _culling(rows), _error_split(points)]
    if points:
        sections += [f"<h2>Images of the last point ({E(point_title(points[-1]))})</h2>",
                     _images(points[-1], sweep_dir)]
    path = Path(sweep_dir) / "report.html"
    output.write_text(path, _page(f"dropbench sweep: {summary['scene']['name']}",
                                  _intro(summary), sections))
    return path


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


def rebuild(run_dir: Path) -> Path:
    from scenes import InputError
    name, doc = read_summary(run_dir)
    try:
        return (write_sweep if name == "sweep.json" else write_run)(Path(run_dir), doc)
    except (KeyError, TypeError, AttributeError, IndexError, FileNotFoundError,
            ValueError) as e:
        raise InputError("folder", f"{Path(run_dir) / name} is incomplete or damaged "
                         f"({type(e).__name__}: {e}); re-run to rewrite it") from None
