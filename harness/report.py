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


def _image_tag(img: np.ndarray, alt: str) -> str:
    """A linear image, tone-mapped, as an inline <img>."""
    return _img_tag(output.png_bytes(tonemap(img)), alt)


def _img_tag(png: bytes, alt: str) -> str:
    return f'<img alt="{E(alt)}" src="{_data_uri(png)}">'


def _ssim_map_png(smap: np.ndarray) -> bytes:
    from matplotlib import colormaps
    rgb = colormaps["magma"](np.clip(1 - smap, 0, 1) ** 0.5)[..., :3]   # bright = large error
    return output.png_bytes(rgb)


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
                m = e.get("metrics") or {}
                pd = m.get("per_droplet") or {}
                r.update(frame_ms=e.get("frame_ms"), iqr=e.get("frame_ms_iqr"),
                         dps=e.get("droplets_per_s"), ssim=m.get("ssim"),
                         ssim_d=m.get("ssim_droplets"), psnr=m.get("psnr"), flip=m.get("flip"),
                         score=m.get("score"), ssim_cov=m.get("ssim_cov"),
                         ssim_covered=m.get("ssim_covered"), flip_cov=m.get("flip_cov"),
                         ratio=m.get("radiance_ratio"), pd_median=pd.get("median"),
                         pd_p90=pd.get("p90"), pd_n=pd.get("droplets"),
                         counts=e.get("counts", {}), settings=e.get("settings", {}),
                         device=e.get("device", ""))
            rows.append(r)
    return rows


SCORE_TEXT = (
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
    "null image scores 1). Frame SSIM, the old dilated-region SSIM, PSNR and FLIP are the "
    "whole-image figures.</p>")


def _table(rows, varying) -> str:
    head = ("<tr><th class=l>backend</th><th class=l>settings</th><th>droplets</th>"
            "<th>frame ms (median)</th><th>IQR</th><th>droplets/s</th>"
            "<th>droplet score</th><th>SSIM cov</th><th>SSIM covered</th><th>FLIP cov</th>"
            "<th>radiance GL/GT</th><th>per-droplet error median / p90 (n)</th>"
            "<th>SSIM frame</th><th>SSIM region</th><th>PSNR dB</th><th>FLIP</th>"
            "<th>GT floor (half vs half)</th><th>primitives</th><th>layers</th>"
            "<th class=l>device</th></tr>")
    body = []
    for r in rows:
        pt = r["point"]
        n = (r["entry"].get("scene") or {}).get("droplets")
        if r["status"] != "ok":
            body.append(f"<tr><td class=l>{E(r['backend'])}</td><td class=\"l bad\" "
                        f"colspan=19>{E(r['status'])}: {E(r['entry'].get('reason', ''))}"
                        "</td></tr>")
            continue
        fl = r["floor"].get("ssim_droplets")
        below = fl is not None and r["ssim_d"] is not None and r["ssim_d"] >= fl
        cls = ' class="below" title="within the GT noise floor"' if below else ""
        unconv = not (pt.get("gt_status") or {}).get("converged", True)
        fl_cell = f"{_f(fl)}{' (not converged)' if unconv else ''}"
        c = r["counts"]
        label = _settings_label({**pt.get("values", {}), **r["settings"]}, varying)
        pd = (f"{_f(r['pd_median'], '.3f')} / {_f(r['pd_p90'], '.3f')} ({r['pd_n']})"
              if r.get("pd_n") else "&ndash;")
        body.append(
            f"<tr><td class=l>{E(r['backend'])}</td><td class=l>{E(label)}</td>"
            f"<td>{E(str(n if n is not None else c.get('droplets', '')))}</td>"
            f"<td>{_f(r['frame_ms'], '.1f')}</td><td>{_f(r['iqr'], '.1f')}</td>"
            f"<td>{_f(r['dps'], '.3g')}</td><td><b>{_f(r.get('score'), '.3f')}</b></td>"
            f"<td>{_f(r.get('ssim_cov'))}</td><td>{_f(r.get('ssim_covered'))}</td>"
            f"<td>{_f(r.get('flip_cov'))}</td><td>{_f(r.get('ratio'), '.3f')}</td>"
            f"<td>{pd}</td><td>{_f(r['ssim'])}</td>"
            f"<td{cls}>{_f(r['ssim_d'])}</td><td>{_f(r['psnr'], '.2f')}</td>"
            f"<td>{_f(r['flip'])}</td><td>{fl_cell}</td><td>{_f(c.get('primitives'), 'd')}</td>"
            f"<td>{_f(c.get('layers_used'), 'd')}</td><td class=l>{E(r['device'])}</td></tr>")
    return f"<table>{head}{''.join(body)}</table>"


def _baselines(points) -> str:
    """The two ends every droplet score is normalised between, per point."""
    out = []
    for p in points:
        nl, fl = p.get("null") or {}, p.get("floor") or {}
        if not nl and not fl:
            continue
        cells = "".join(f"<td>{_f(nl.get(m))}</td><td>{_f(fl.get(m))}</td>"
                        for m in ("ssim_cov", "ssim_covered", "flip_cov"))
        pdn = (nl.get("per_droplet") or {}).get("median")
        room = (None if fl.get("ssim_cov") is None or nl.get("ssim_cov") is None
                else fl["ssim_cov"] - nl["ssim_cov"])
        low = ' class="bad" title="the reference barely tells droplets from none: the score ' \
              'is mostly noise"' if room is not None and room < 0.05 else ""
        out.append(f"<tr><td class=l>{E(point_title(p))}</td>{cells}<td>{_f(pdn, '.3f')}</td>"
                   f"<td{low}>{_f(room, '.3f')}</td></tr>")
    if not out:
        return ""
    return ("<table><tr><th class=l>point</th><th>SSIM cov: null</th><th>floor</th>"
            "<th>SSIM covered: null</th><th>floor</th><th>FLIP cov: null</th><th>floor</th>"
            "<th>per-droplet error of the null</th><th>headroom (floor &minus; null)</th>"
            "</tr>" + "".join(out) + "</table>")


def _per_droplet_bins(rows) -> str:
    sel = [r for r in rows if r["status"] == "ok" and r.get("pd_n")]
    if not sel:
        return ""
    from .droplet_metrics import BIN_NAMES
    head = "".join(f"<th>{E(b)}</th>" for b in BIN_NAMES)
    out = []
    for r in sel:
        bins = r["entry"]["metrics"]["per_droplet"]["bins"]
        cells = "".join(
            f"<td>{_f(bins[b]['median'], '.3f')} / {_f(bins[b]['p90'], '.3f')} "
            f"({bins[b]['droplets']})</td>" for b in BIN_NAMES)
        out.append(f"<tr><td class=l>{E(r['backend'])}</td><td class=l>"
                   f"{E(point_title(r['point']))}</td>{cells}</tr>")
    return ("<h3>Per-droplet error by projected radius (median / p90 of the relative error, "
            "droplets)</h3><table><tr><th class=l>backend</th><th class=l>point</th>" + head
            + "</tr>" + "".join(out) + "</table>")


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
    key = "score" if any(r.get("score") is not None for r in rows) else "ssim_d"
    pts = [r for r in rows if r["status"] == "ok" and r.get(key) is not None
           and r.get("frame_ms")]
    if not pts:
        return "<p>No speed-vs-error plot: no entry has both a frame time and a GT metric.</p>"
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(8, 4.5), dpi=100)
    for b in sorted({r["backend"] for r in pts}):
        sel = [r for r in pts if r["backend"] == b]
        ax.scatter([r["frame_ms"] for r in sel], [r[key] for r in sel], label=b, s=28)
    xy = [(r["frame_ms"], r[key]) for r in pts]
    front = pareto(xy)
    ax.plot([xy[i][0] for i in front], [xy[i][1] for i in front], "k--", lw=1,
            label="Pareto front")
    if key == "score":
        ax.axhline(1.0, color="gray", lw=1, ls=":", label="reference floor (1)")
        ax.axhline(0.0, color="#b00", lw=1, ls=":", label="no droplets drawn (0)")
    else:
        floors = [r["floor"].get("ssim_droplets") for r in pts
                  if r["floor"].get("ssim_droplets")]
        if floors:
            ax.axhline(float(np.median(floors)), color="gray", lw=1, ls=":",
                       label="GT noise floor (median)")
    ax.set_xscale("log")
    ax.margins(x=0.15, y=0.15)
    ax.set_xlabel("frame time, ms (median)")
    ax.set_ylabel("droplet score (normalised SSIM cov)" if key == "score" else
                  "droplet-region SSIM vs ground truth")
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


SPLIT_LABELS = {"tessellation": "tessellation", "coverage": "sub-pixel coverage",
                "local_scene": "local scene in refraction/reflection",
                "droplet_droplet": "light between droplets",
                "model_and_glints": "shading model + sun glints", "gt_noise": "GT noise"}


def _error_split(points) -> str:
    from .evaluate import SPLIT_PARTS
    bars, rows = [], []
    for p in points:
        split = p.get("error_split")
        if not split:
            continue
        for name, parts in split["entries"].items():
            label = f"{name} @ {point_title(p)}" if len(points) > 1 else name
            bars.append((label, parts))
            rows.append(f"<tr><td class=l>{E(label)}</td><td>{_f(parts['total'])}</td>"
                        + "".join(f"<td>{_f(parts[k])}</td>" for k in SPLIT_PARTS) + "</tr>")
    if not rows:
        return ("<h2>Error split</h2><p>No error split: it needs a ground truth, gl-impostor "
                "and the ablation references (run without --no-ablation).</p>")
    refs = next(p["error_split"]["references"] for p in points if p.get("error_split"))
    text = ("<h2>Error split (1 &minus; SSIM cov), by ablation</h2><p>Each part is the score "
            "gained by removing one cause: <i>tessellation</i> gl-impostor (exact spheres) "
            "against this backend; <i>sub-pixel coverage</i> gl-impostor at supersample 8 "
            "against gl-impostor; <i>local scene</i> scoring that image against a ground truth "
            "whose droplets do not see the occluders (<code>ablation=envonly</code>) instead "
            "of the full one; <i>light between droplets</i> against one whose droplets see "
            "only the sky (<code>isolated</code>); <i>GT noise</i> 1 &minus; the reference's "
            "predicted floor; <i>shading model + sun glints</i> what is left. The parts sum to "
            f"the total. References: {E(', '.join(f'{k}: {v}' for k, v in refs.items()))}.</p>")
    head = ("<table><tr><th class=l>backend</th><th>total</th>"
            + "".join(f"<th>{E(SPLIT_LABELS[k])}</th>" for k in SPLIT_PARTS) + "</tr>")
    return text + _split_plot(bars) + head + "".join(rows) + "</table>"


def _split_plot(bars) -> str:
    from .evaluate import SPLIT_PARTS
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(10, 1.6 + 0.45 * len(bars)), dpi=100)
    y = np.arange(len(bars))
    pos, neg = np.zeros(len(bars)), np.zeros(len(bars))
    for k in SPLIT_PARTS:
        v = np.array([b[1][k] for b in bars], float)
        left = np.where(v >= 0, pos, neg)
        ax.barh(y, v, left=left, label=SPLIT_LABELS[k], height=0.6)
        pos += np.maximum(v, 0)
        neg += np.minimum(v, 0)
    ax.scatter([b[1]["total"] for b in bars], y, color="k", marker="|", s=200, zorder=3,
               label="total")
    ax.set_yticks(y, [b[0] for b in bars], fontsize=8)
    ax.axvline(0, color="gray", lw=0.8)
    ax.set_xlabel("1 - SSIM cov (parts; a negative part is a cause that helped)")
    ax.legend(fontsize=8, loc="center left", bbox_to_anchor=(1.01, 0.5))
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", bbox_inches="tight")
    plt.close(fig)
    return f'<div class=plot>{_img_tag(buf.getvalue(), "error split")}</div>'


def gt_sentence(p) -> str:
    """What the reference is and whether it converged, in one paragraph."""
    floor, st = p.get("noise_floor") or {}, p.get("gt_status")
    if st is None:
        return "<p>No ground truth: errors are not measured.</p>"
    used = st.get("estimator_used", st.get("estimator"))
    how = (f"median-of-means of {st.get('shards')} shards (biased, firefly-robust; its "
           f"droplet radiance is {100 * st['mom_bias']:+.1f} % off the mean)"
           if used == "mom" and st.get("mom_bias") is not None else
           f"median-of-means of {st.get('shards')} shards (biased, firefly-robust)"
           if used == "mom" else
           f"mean of {st.get('shards')} shards" if st["mode"] == "converge"
           else "one render; floor from a second seed")
    took = f", {st['seconds']:.0f} s" if st.get("seconds") is not None else ""
    state = ("converged" if st["converged"] else
             '<b class=bad>NOT converged</b> (errors near its floor measure its noise)')
    note = f" <b class=bad>{E(st['estimator_note'])}</b>." if st.get("estimator_note") else ""
    return (f"<p>Ground truth: {st.get('spp')} spp, {how}{took}.{note} Noise floor (half "
            f"against half) SSIM frame {_f(floor.get('ssim'))}, droplet region "
            f"{_f(floor.get('ssim_droplets'))} against the target "
            f"{_f(st.get('target'), '.3g')}: {state}.</p>")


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
        figs.append(f"<figure>{_image_tag(img, 'ground truth')}<figcaption>"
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
        figs.append(f"<figure>{_image_tag(img, name)}<figcaption><b>{E(name)}"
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
    sections = ["<h2>Throughput and error</h2>", SCORE_TEXT, _table(rows, None),
                _baselines([p]), _per_droplet_bins(rows), gt_sentence(p),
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
                SCORE_TEXT, _table(rows, varying), _baselines(points),
                _per_droplet_bins(rows), _culling(rows), _error_split(points)]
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
    from . import results_csv
    name, doc = read_summary(run_dir)
    try:
        results_csv.write(Path(run_dir) / "results.csv",
                          doc["points"] if name == "sweep.json" else [doc["point"]])
        return (write_sweep if name == "sweep.json" else write_run)(Path(run_dir), doc)
    except (KeyError, TypeError, AttributeError, IndexError, FileNotFoundError,
            ValueError) as e:
        raise InputError("folder", f"{Path(run_dir) / name} is incomplete or damaged "
                         f"({type(e).__name__}: {e}); re-run to rewrite it") from None
