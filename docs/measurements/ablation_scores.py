"""A sweep's entries scored against its ablation ground truths too (the error split's `envonly`
GT: droplets see droplets but no occluders after the first hit; `isolated`: droplets see only
the environment), with their mean droplet radiance over the GT's coverage (null image
subtracted). Prints CSV. Run from the repository:
    .venv/bin/python docs/measurements/ablation_scores.py results/sweeps/<sweep folder>"""
import csv
import json
import sys
from pathlib import Path

from harness.score import droplet_metrics as dm
from harness.run import evaluate

root = Path(sys.argv[1])
out = csv.writer(sys.stdout)
out.writerow(["point", "backend", "score", "ssim_cov_full", "ssim_cov_envonly",
              "ssim_cov_isolated", "radiance", "radiance_full_gt", "radiance_envonly_gt",
              "radiance_isolated_gt", "frame_ms"])
for pdir in sorted((root / "points").iterdir()):
    pt = json.loads((pdir / "point.json").read_text())
    r = evaluate.reference(pdir, pt["entries"], pt["gt_entries"], pt["references"])
    cov, null = r["cov"], r["null"]

    def radiance(img):
        return float(((dm.luminance(img) - dm.luminance(null)) * cov).sum() / cov.sum())

    def ssim(img, ref):
        return dm.region_scores(img, ref, cov, with_flip=False)["ssim_cov"]

    abl = {k: evaluate.image(pdir, r["refs"][k]) for k in ("envonly", "isolated")}
    for name, e in pt["entries"].items():
        if e["status"] != "ok":
            continue
        img = evaluate.image(pdir, e)
        m = e["metrics"]
        out.writerow([pdir.name, name, f"{m['score']:.4f}", f"{m['ssim_cov']:.4f}",
                      f"{ssim(img, abl['envonly']):.4f}", f"{ssim(img, abl['isolated']):.4f}",
                      f"{radiance(img):.4f}", f"{radiance(r['ref']):.4f}",
                      f"{radiance(abl['envonly']):.4f}", f"{radiance(abl['isolated']):.4f}",
                      f"{e['frame_ms']:.1f}" if e.get("frame_ms") else ""])
