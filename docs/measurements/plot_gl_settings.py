"""Speed against error of the GL settings (gl-settings-tire-spray-640x360.json -> .png):
one panel per density, gl-impostor's points labelled, the Pareto front drawn.
Run from the repository: .venv/bin/python docs/measurements/plot_gl_settings.py"""
import json
from pathlib import Path

import matplotlib
import matplotlib.ticker
matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from harness.report.charts import pareto  # noqa: E402

HERE = Path(__file__).parent
doc = json.loads((HERE / "gl-settings-tire-spray-640x360.json").read_text())
fig, axes = plt.subplots(1, 3, figsize=(18, 6.5))
for ax, n in zip(axes, (1000, 10000, 100000)):
    rows = [r for r in doc["rows"] if r["droplets"] == n and r["backend"] == "gl-impostor"]
    xy = [(r["frame_ms_median"], r["score"]) for r in rows]
    ax.scatter(*zip(*xy), s=18)
    for r in rows:
        ax.annotate(r["settings"].replace("coverage=", "").replace("local_env=", "")
                    .replace("supersample=", "x").replace("shade_samples=", "s"),
                    (r["frame_ms_median"], r["score"]), fontsize=7, xytext=(3, 3),
                    textcoords="offset points")
    front = [xy[i] for i in pareto(xy)]
    ax.plot(*zip(*front), "k--", lw=0.8, label="Pareto front")
    ref = doc["references"][str(n)]
    ax.set(xscale="log", xlabel="frame time, ms (median of 5; llvmpipe)",
           ylabel="droplet score (normalised ssim_cov)",
           title=f"tire spray {n:,} droplets, 640x360 (GT floor {ref['floor_ssim_cov']:.3f})")
    ax.xaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())   # no overlapping labels
    ax.xaxis.set_major_formatter(matplotlib.ticker.FormatStrFormatter("%g"))
    ax.axhline(0, color="grey", lw=0.5)
    ax.legend(loc="lower right")
fig.suptitle("gl-impostor settings: speed against error (2-core AMD EPYC, Mesa llvmpipe 22.3.6)")
fig.tight_layout()
fig.savefig(HERE / "gl-settings-tire-spray-640x360.png", dpi=90)
