"""How close a GL image is to the GT, next to how close the GT's two seeds are to each other,
per band of GT droplet coverage: where the reference's own noise (sun glints through chains of
droplets, which do not average out with spp) sets what any renderer could score against it.
Prints CSV. Usage (from the repository root), for sweep points rendered with their GT seeds:
  .venv/bin/python docs/measurements/gt_noise_regions.py <point dir> [<point dir> ...]"""
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))
from harness.score.metrics import ssim  # noqa: E402

BANDS = ((0.01, 0.3), (0.3, 0.9), (0.9, 1.01), (0.01, 1.01))
print("point,coverage_band,weight,ssim_seed1_seed0,ssim_gl_seed0,ssim_gl_mean_of_seeds,"
      "radiance_gl_over_gt,abs_diff_seed1_seed0,abs_diff_gl_seed0")
for d in map(Path, sys.argv[1:]):
    cov = np.load(d / "gt-seed0" / "coverage.npy")
    gt0, gt1 = (np.load(d / f"gt-seed{k}" / "image.npy") for k in (0, 1))
    gl = np.load(d / "gl-impostor" / "image.npy")
    maps = [ssim(gt1, gt0)[2], ssim(gl, gt0)[2], ssim(gl, 0.5 * (gt0 + gt1))[2]]
    for lo, hi in BANDS:
        m = (cov >= lo) & (cov < hi)
        w, ref = cov[m], gt0[m].mean()
        s = [np.average(x[m], weights=w) for x in maps]
        print(f"{d.name},{lo}-{min(hi, 1)},{w.sum():.0f},{s[0]:.3f},{s[1]:.3f},{s[2]:.3f},"
              f"{gl[m].mean() / ref:.3f},{np.abs(gt1[m] - gt0[m]).mean() / ref:.3f},"
              f"{np.abs(gl[m] - gt0[m]).mean() / ref:.3f}")
