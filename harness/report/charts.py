"""The report's charts (matplotlib, PNG bytes): speed against error, frame time against
droplets, the culling speed-up, error per projected-radius bin and the error split. Each takes
the report's flat rows (harness.report.page.entry_rows) and returns None when the data cannot
show it (one droplet count, no cascade run, ...), so the report says why instead of drawing
nothing."""
from __future__ import annotations

import io
from collections import defaultdict

import numpy as np

SPLIT_LABELS = {"tessellation": "tessellation", "coverage": "sub-pixel coverage",
                "shading_lod": "shading level of detail",
                "local_scene": "local scene in refraction/reflection",
                "droplet_droplet": "light between droplets",
                "model_and_glints": "shading model + sun glints", "gt_noise": "GT noise"}


def _own(rows):
    """Rows with a render of their own (a render shared by several sweep points counts once)."""
    return [r for r in rows if r["status"] == "ok" and not r.get("shared_from")]


def _plt():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def _png(fig) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", bbox_inches="tight")
    _plt().close(fig)
    return buf.getvalue()


def _plain_log_axis(axis):
    """Log axis ticks as plain numbers (50, 100, 200), not 5x10^1."""
    from matplotlib.ticker import FuncFormatter, LogLocator
    fmt = FuncFormatter(lambda v, _: f"{v:g}")
    axis.set_major_locator(LogLocator(base=10, subs=(1.0, 2.0, 5.0)))
    axis.set_major_formatter(fmt)
    axis.set_minor_formatter(FuncFormatter(lambda v, _: ""))


def pareto(points_xy):
    """Indices of the points no other point beats on both (lower x, higher y)."""
    idx = sorted(range(len(points_xy)), key=lambda i: (points_xy[i][0], -points_xy[i][1]))
    front, best = [], -np.inf
    for i in idx:
        if points_xy[i][1] > best:
            front.append(i)
            best = points_xy[i][1]
    return front


def _quartiles(r):
    st = r["entry"].get("frame_ms_stats") or {}
    if "q1" in st:
        return st["q1"], st["q3"]
    half = (r.get("iqr") or 0.0) / 2            # records from before q1/q3 were kept
    return r["frame_ms"] - half, r["frame_ms"] + half


def speed_error(rows, key: str) -> bytes | None:
    """Frame time (median, IQR bars) against `key` ('score' or 'ssim_d'), every point labelled,
    the Pareto front of each scene dashed. The score is normalised per scene (its null = 0, its floor = 1),
    so one pair of lines holds for every scene; raw SSIM gets one floor line per scene."""
    pts = [r for r in _own(rows) if r.get(key) is not None and r.get("frame_ms")]
    if not pts:
        return None
    plt = _plt()
    fig, ax = plt.subplots(figsize=(9, 5), dpi=100)
    colours = {}
    for b in sorted({r["backend"] for r in pts}):
        sel = [r for r in pts if r["backend"] == b]
        q = np.array([_quartiles(r) for r in sel])
        x = np.array([r["frame_ms"] for r in sel])
        y = np.array([r[key] for r in sel])
        h = ax.errorbar(x, y, xerr=[x - q[:, 0], q[:, 1] - x], fmt="o", ms=5, capsize=3,
                        label=f"{b} (bars: frame-time IQR)")
        colours[b] = h[0].get_color()
        for r, xi, yi in zip(sel, x, y):
            if r.get("label"):
                ax.annotate(r["label"], (xi, yi), xytext=(4, 4), textcoords="offset points",
                            fontsize=7, color=colours[b])
    scenes = sorted({r["scene_id"] for r in pts})
    for i, sid in enumerate(scenes):      # a front compares renderers of one scene only
        xy = [(r["frame_ms"], r[key]) for r in pts if r["scene_id"] == sid]
        front = pareto(xy)
        ax.plot([xy[j][0] for j in front], [xy[j][1] for j in front], "k--", lw=1,
                label=("Pareto front" + (" (per scene)" if len(scenes) > 1 else ""))
                if i == 0 else None)
    if key == "score":
        ax.axhline(1.0, color="gray", lw=1, ls=":", label="the scene's reference floor (1)")
        ax.axhline(0.0, color="#b00", lw=1, ls=":", label="no droplets drawn (0)")
        ax.set_ylabel("droplet score (normalised SSIM cov)")
    else:
        floors = {}
        for r in pts:
            f = r["floor"].get("ssim_droplets")
            if f is not None:
                floors.setdefault(r["scene_id"], f)
        for i, (sid, f) in enumerate(sorted(floors.items())):
            ax.axhline(f, color="gray", lw=1, ls=(0, (1, 1 + i)), label=f"GT floor, {sid}")
        ax.set_ylabel("droplet-region SSIM vs ground truth")
    ax.set_xscale("log")
    _plain_log_axis(ax.xaxis)
    ax.margins(x=0.15, y=0.15)
    ax.set_xlabel("frame time, ms (median)")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=7, loc="center left", bbox_to_anchor=(1.01, 0.5))
    return _png(fig)


def _series(rows, group_key):
    """(backend, culling) -> [(x, row)] for ok rows, x from group_key(row)."""
    out = defaultdict(list)
    for r in _own(rows):
        if r.get("frame_ms"):
            x = group_key(r)
            if x is not None:
                out[(r["backend"], r["settings"].get("culling", ""))].append((x, r))
    return out


def scaling(rows) -> tuple[bytes, dict] | None:
    """Frame time against droplet count, log-log, per backend and culling mode, with the
    least-squares slope of log time on log count (1 = linear in droplets). Needs at least
    two droplet counts in one series. Returns (PNG, {series label: slope})."""
    series = _series(rows, lambda r: r.get("droplets"))
    fits = {}
    plt = _plt()
    fig, ax = plt.subplots(figsize=(8, 4.5), dpi=100)
    for (b, cull), pts in sorted(series.items()):
        by_n = defaultdict(list)
        for n, r in pts:
            by_n[n].append(r["frame_ms"])
        if len(by_n) < 2:
            continue
        n = np.array(sorted(by_n), float)
        t = np.array([np.median(by_n[k]) for k in sorted(by_n)])
        slope = float(np.polyfit(np.log(n), np.log(t), 1)[0])
        name = f"{b}{' ' + cull if cull else ''}"
        fits[name] = slope
        ax.plot(n, t, "o-", label=f"{name} (slope {slope:.2f})")
    if not fits:
        plt.close(fig)
        return None
    ax.set_xscale("log")
    ax.set_yscale("log")
    _plain_log_axis(ax.xaxis)
    _plain_log_axis(ax.yaxis)
    ax.set_xlabel("droplets")
    ax.set_ylabel("frame time, ms (median)")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)
    return _png(fig), fits


def culling_speedup(rows, varying) -> bytes | None:
    """Frame time with culling=none over culling=cascade, same backend, same everything else,
    against peel_layers. Needs both modes in the data."""
    def rest(r):
        st = {k: v for k, v in r["settings"].items()
              if k not in ("culling", "peel_layers", "warmup", "frames")}
        grid = {k: v for k, v in r["values"].items() if k not in ("culling", "peel_layers")}
        return repr(sorted({**st, **grid}.items()))
    by = defaultdict(dict)
    for r in _own(rows):
        if r.get("frame_ms") and "culling" in r["settings"]:
            k = (r["backend"], r["settings"].get("peel_layers"), rest(r))
            by[k][r["settings"]["culling"]] = r["frame_ms"]
    pairs = defaultdict(list)                    # backend -> [(layers, speed-up)]
    for (b, layers, _), t in by.items():
        if "none" in t and "cascade" in t:
            pairs[b].append((layers, t["none"] / t["cascade"]))
    if not pairs:
        return None
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7, 4), dpi=100)
    layers = sorted({x for v in pairs.values() for x, _ in v})
    w = 0.8 / len(pairs)
    for i, (b, v) in enumerate(sorted(pairs.items())):
        for j, L in enumerate(layers):
            s = [s for x, s in v if x == L]
            if s:       # several other settings per layer count: their median, with range
                ax.bar(j + i * w, np.median(s), w, color=f"C{i}",
                       yerr=[[np.median(s) - min(s)], [max(s) - np.median(s)]] if len(s) > 1
                       else None, capsize=3, label=b if j == 0 or L == layers[0] else None)
    ax.axhline(1.0, color="gray", lw=1, ls=":")
    ax.set_xticks(np.arange(len(layers)) + 0.4 - w / 2, [str(L) for L in layers])
    ax.set_xlabel("peel layers")
    ax.set_ylabel("speed-up, frame time none / cascade")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3, axis="y")
    return _png(fig)


def radius_bins(rows) -> bytes | None:
    """Per-droplet relative error (median, bar to p90) per projected-radius bin, per entry."""
    from harness.score.droplet_metrics import BIN_NAMES
    sel = [r for r in _own(rows) if r.get("pd_n")]
    if not sel:
        return None
    if len(sel) > MAX_BARS:          # a big sweep: the best and the worst entry per backend
        sel = _extremes(sel)
    plt = _plt()
    fig, ax = plt.subplots(figsize=(8, 4), dpi=100)
    x = np.arange(len(BIN_NAMES))
    w = 0.8 / len(sel)
    for i, r in enumerate(sel):
        bins = r["entry"]["metrics"]["per_droplet"]["bins"]
        med = np.array([np.nan if bins[b]["median"] is None else bins[b]["median"]
                        for b in BIN_NAMES], float)
        p90 = np.array([np.nan if bins[b]["p90"] is None else bins[b]["p90"]
                        for b in BIN_NAMES], float)
        label = r["backend"] + (f" ({r['label']})" if r.get("label") else "")
        ax.bar(x + i * w, med, w, label=label, color=f"C{i % 10}",
               yerr=[np.zeros_like(med), np.nan_to_num(p90 - med)], capsize=2)
    ax.set_xticks(x + 0.4 - w / 2, [f"{b}\n" for b in BIN_NAMES])
    ax.set_xlabel("projected droplet radius")
    ax.set_ylabel("relative error of a droplet's light\n(median; bar to the 90th percentile)")
    ax.grid(alpha=0.3, axis="y")
    ax.legend(fontsize=7, loc="center left", bbox_to_anchor=(1.01, 0.5))
    return _png(fig)


MAX_BARS = 8


def _extremes(rows):
    out = []
    for b in sorted({r["backend"] for r in rows}):
        sel = sorted((r for r in rows if r["backend"] == b), key=lambda r: r["pd_median"])
        out += [sel[0], sel[-1]] if len(sel) > 1 else sel
    return out


def error_split(bars) -> bytes:
    """bars: [(label, parts)], stacked horizontally; negative parts to the left of 0."""
    from harness.run.evaluate import SPLIT_PARTS
    plt = _plt()
    fig, ax = plt.subplots(figsize=(10, 1.6 + 0.45 * len(bars)), dpi=100)
    y = np.arange(len(bars))
    pos, neg = np.zeros(len(bars)), np.zeros(len(bars))
    for k in SPLIT_PARTS:
        v = np.nan_to_num(np.array([b[1][k] for b in bars], float))   # None: not measured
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
    return _png(fig)
