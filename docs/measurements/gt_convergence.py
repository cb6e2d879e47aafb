"""Does the tire-spray GT converge, and what do GL images score against its longest estimate?
From the S shards of a converging GT (independent renders of k spp each): the droplet-region
SSIM (ssim_cov) between two disjoint groups of K shards, for K = 1, 2, 4, ... and S/2 (how well two
GTs of K k spp agree), and of one shard and of K shards against the other S - K (how a K k-spp
GT scores against the longest reference left); then each GL image against the mean of all S
shards. Prints CSV. Usage (from the repository root), for a sweep point rendered with
--gt-target (its gt-shards folder holds the shards):
  .venv/bin/python docs/measurements/gt_convergence.py <point dir> [<gl image.npy> ...]"""
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))
from harness.gt import converge  # noqa: E402
from harness.score import droplet_metrics as dm  # noqa: E402

DRAWS = 4        # random partitions per group size (SSIM of the frame each: 0.1 s)


def main(point, gl_images):
    dirs = sorted((Path(point) / "gt-shards").glob("shard-*"),
                  key=lambda d: int(d.name.split("-")[1]))
    shards = converge.load(dirs)
    cov = np.load(next(d / "coverage.npy" for d in dirs if (d / "coverage.npy").exists()))
    s = len(shards)
    rng = np.random.default_rng(0)
    print("what,shards_a,shards_b,draws,ssim_cov_median,ssim_cov_min,ssim_cov_max")

    def row(what, p, q, draws):
        v = []
        for _ in range(draws):
            perm = rng.permutation(s)
            a, b = shards[perm[:p]].mean(0), shards[perm[p:p + q]].mean(0)
            v.append(dm.region_scores(a, b, cov, with_flip=False)["ssim_cov"])
        print(f"{what},{p},{q},{len(v)},{np.median(v):.3f},{min(v):.3f},{max(v):.3f}")

    sizes = sorted({2 ** i for i in range(s.bit_length()) if 2 ** i <= s // 2} | {s // 2})
    for k in sizes:
        row("groups_agree", k, k, DRAWS)
    for k in sizes:
        row("against_the_rest", k, s - k, DRAWS)
    ref = shards.mean(0)
    for path in gl_images:
        sc = dm.region_scores(np.load(path), ref, cov, with_flip=False)
        print(f"{path},gl,{s},1,{sc['ssim_cov']:.3f},{sc['ssim_cov']:.3f},{sc['ssim_cov']:.3f}")


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2:])
