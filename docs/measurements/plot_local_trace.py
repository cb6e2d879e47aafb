"""Speed against error at tire spray 10^4, 640x360, gl-impostor: the defaults sweep
(gl-defaults-tire-spray-1e4-640x360.csv) with the local_env = trace sweeps
(local-trace-tire-spray-1e4-640x360.csv), against the same 1024-spp GT, each point labelled by
what it changes from the defaults, the Pareto front over both drawn -> local-trace-....png.
Run from the repository: .venv/bin/python docs/measurements/plot_local_trace.py"""
import csv
from pathlib import Path

import matplotlib
matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from harness.charts import _plain_log_axis, pareto  # noqa: E402

HERE = Path(__file__).parent
NAME = "local-trace-tire-spray-1e4-640x360"
DEFAULTS = {"shade_lod_px": "2", "local_env": "cubemap", "interdroplet": "none",
            "coverage": "raster", "supersample": "1", "sun_shadow": "none", "shade_samples": "1"}
SHORT = {"shade_lod_px": lambda v: "lod" + v, "supersample": lambda v: "ss" + v,
         "sun_shadow": lambda v: "shadow", "shade_samples": lambda v: "samples" + v}


def points(name, trace):
    for r in csv.DictReader((HERE / f"{name}.csv").open()):
        if r["status"] != "ok" or r["backend"] != "gl-impostor":
            continue
        s = {k: r.get("set." + k, DEFAULTS[k]).removesuffix(".0") or DEFAULTS[k]
             for k in DEFAULTS}
        label = " ".join(SHORT.get(k, str)(v) for k, v in s.items() if v != DEFAULTS[k])
        yield float(r["frame_ms"]), float(r["metric.score"]), label or "defaults", trace


pts = list(points("gl-defaults-tire-spray-1e4-640x360", False)) + list(points(NAME, True))
fig, ax = plt.subplots(figsize=(12, 8))
for trace, colour, legend in ((False, "tab:blue", "cubemap / probe"),
                              (True, "tab:red", "local_env=trace")):
    mine = [p for p in pts if p[3] == trace]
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
fig.savefig(HERE / f"{NAME}.png", dpi=110)
