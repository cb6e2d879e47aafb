"""Speed against error of the GL settings at tire spray 10^4, 640x360 (one sweep:
gl-defaults-tire-spray-1e4-640x360.csv -> .png), a panel per backend, each point labelled by
what it changes from the defaults (lod0: shade_lod_px=0, the paper's full model), the Pareto
front drawn.
Run from the repository: .venv/bin/python docs/measurements/plot_gl_defaults.py"""
import csv
from pathlib import Path

import matplotlib
matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from harness.report.charts import _plain_log_axis, pareto  # noqa: E402

HERE = Path(__file__).parent
NAME = "gl-defaults-tire-spray-1e4-640x360"
DEFAULTS = {"shade_lod_px": "2", "local_env": "cubemap", "interdroplet": "none",
            "coverage": "raster", "supersample": "1"}
SHORT = {"shade_lod_px": lambda v: "lod" + v, "local_env": str, "interdroplet": str,
         "coverage": str, "supersample": lambda v: "ss" + v}
rows = [r for r in csv.DictReader((HERE / f"{NAME}.csv").open()) if r["status"] == "ok"]
fig, axes = plt.subplots(1, 2, figsize=(16, 7), sharey=True)
for ax, backend in zip(axes, ("gl-impostor", "gl-tess")):
    mine = [r for r in rows if r["backend"] == backend]
    xy = [(float(r["frame_ms"]), float(r["metric.score"])) for r in mine]
    ax.scatter(*zip(*xy), s=16)
    for r, p in zip(mine, xy):
        grid = {k: r["grid." + k].removesuffix(".0") for k in DEFAULTS}
        diff = [SHORT[k](v) for k, v in grid.items() if v != DEFAULTS[k]]
        ax.annotate(" ".join(diff) or "defaults", p, fontsize=7, xytext=(3, 2),
                    textcoords="offset points")
    front = sorted(xy[i] for i in pareto(xy))
    ax.plot(*zip(*front), "k--", lw=0.8, label="Pareto front")
    ax.set(xscale="log", title=backend, xlabel="frame time, ms (median of 5; llvmpipe)")
    _plain_log_axis(ax.xaxis)
    ax.legend(loc="lower right")
axes[0].set_ylabel("droplet score (0 = no droplets, 1 = the GT's noise floor)")
fig.suptitle("tire spray 10^4, 640x360, against a 1024-spp GT")
fig.tight_layout()
fig.savefig(HERE / f"{NAME}.png", dpi=110)
