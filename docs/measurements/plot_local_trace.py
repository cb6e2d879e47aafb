"""Speed against error at tire spray 10^4, 640x360, gl-impostor: the defaults sweep
(gl-defaults-tire-spray-1e4-640x360.csv) with the local_env = trace sweeps
(local-trace-tire-spray-1e4-640x360.csv), against the same 1024-spp GT, each point labelled by
what it changes from the defaults, the Pareto front over both drawn -> local-trace-....png.
`draw` is shared with plot_abuffer.py.
Run from the repository: .venv/bin/python docs/measurements/plot_local_trace.py"""
import csv
from pathlib import Path

import matplotlib
matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from harness.report.charts import _plain_log_axis, pareto  # noqa: E402

HERE = Path(__file__).parent
DEFAULTS = {"shade_lod_px": "2", "local_env": "cubemap", "interdroplet": "none",
            "coverage": "raster", "supersample": "1", "sun_shadow": "none", "shade_samples": "1",
            "depth_order": "peel"}
SHORT = {"shade_lod_px": lambda v: "lod" + v, "supersample": lambda v: "ss" + v,
         "sun_shadow": lambda v: "shadow", "shade_samples": lambda v: "samples" + v}


def points(name, series):
    for r in csv.DictReader((HERE / f"{name}.csv").open()):
        if r["status"] != "ok" or r["backend"] != "gl-impostor":
            continue
        s = {k: (r.get("set." + k) or DEFAULTS[k]).removesuffix(".0") for k in DEFAULTS}
        label = " ".join(SHORT.get(k, str)(v) for k, v in s.items() if v != DEFAULTS[k])
        yield float(r["frame_ms"]), float(r["metric.score"]), label or "defaults", series


def draw(series, out, keep=lambda label: True):
    """series: (csv name, colour, legend) each; the front over all of them -> out.png;
    keep(label): which points to draw."""
    pts = [p for i, (name, _, _) in enumerate(series) for p in points(name, i) if keep(p[2])]
    fig, ax = plt.subplots(figsize=(12, 8))
    for i, (_, colour, legend) in enumerate(series):
        mine = [p for p in pts if p[3] == i]
        ax.scatter([p[0] for p in mine], [p[1] for p in mine], s=16, c=colour, label=legend)
    for x, y, label, _ in pts:
        ax.annotate(label, (x, y), fontsize=6, xytext=(3, 2), textcoords="offset points")
    xy = [(p[0], p[1]) for p in pts]
    front = sorted(xy[i] for i in pareto(xy))
    ax.plot(*zip(*front), "k--", lw=0.8, label="Pareto front")
    ax.set(xscale="log", xlabel="frame time, ms (median of 5; llvmpipe)",
           ylabel="droplet score (0 = no droplets, 1 = the GT's noise floor)",
           title="gl-impostor, tire spray 10^4, 640x360, against a 1024-spp GT")
    _plain_log_axis(ax.xaxis)
    ax.legend(loc="lower right")
    fig.tight_layout()
    fig.savefig(HERE / f"{out}.png", dpi=110)


if __name__ == "__main__":
    draw([("gl-defaults-tire-spray-1e4-640x360", "tab:blue", "cubemap / probe"),
          ("local-trace-tire-spray-1e4-640x360", "tab:red", "local_env=trace")],
         "local-trace-tire-spray-1e4-640x360")
