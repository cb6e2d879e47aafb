"""gl-impostor configurations, rendered on a run's scene, scored against the run's three GTs
(full, `envonly`, `isolated`) by coverage-weighted SSIM and luminance, and by the droplets'
light: each droplet's contribution (its footprint minus the null image, as the per-droplet
metric) summed, GL over GT. Run from the repository on a `run` or `demo` folder rendered with
its ablation GTs, one configuration per argument (comma-separated settings, '' = defaults):
    .venv/bin/python docs/measurements/gl_against_ablation_gts.py results/<run> '' \
        supersample=8 supersample=8,shade_lod_px=0 supersample=8,env_orders=3"""
import sys
from pathlib import Path

import numpy as np

from backends.base import load_backend
from harness.score import droplet_metrics as dm
from scenes.io import load as load_scene

run = Path(sys.argv[1])
scene = load_scene(run / "scene.toml")
cov = np.load(run / "gt" / "coverage.npy")
null = np.load(run / "gt-null" / "image.npy").astype(np.float64)
refs = {k: np.load(run / k / "image.npy").astype(np.float64)
        for k in ("gt", "gt-envonly", "gt-isolated")}
ids, radius = dm.footprints(scene)
owned = np.bincount(ids[ids >= 0], minlength=len(radius)) > 0


print("configuration | GT | ssim_cov | luminance GL/GT | droplets' light GL/GT")
for cfg in sys.argv[2:]:
    st = dict(kv.split("=", 1) for kv in cfg.split(",") if kv)     # parsed as --set is
    b = load_backend("gl-impostor")()
    b.prepare(scene, b.settings(st))
    img = b.render().image.astype(np.float64)
    b.close()
    c_gl = dm.contributions(img, null, ids, len(radius))
    for name, ref in refs.items():
        s = dm.region_scores(img, ref, cov, with_flip=False)
        c_gt = dm.contributions(ref, null, ids, len(radius))
        sig = owned & (np.abs(c_gt) > 1e-3 * np.abs(c_gt[owned]).max())
        print(f"{cfg or 'defaults'} | {name} | {s['ssim_cov']:.4f} | "
              f"{s['radiance_ratio']:.3f} | {c_gl[sig].sum() / c_gt[sig].sum():.3f}")
