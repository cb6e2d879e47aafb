"""Do two references of different seeds agree? Renders two converging GTs with
`dropbench gt` (seeds 0 and 500000, everything else the same), times each, and scores one
against the other: ssim_cov (coverage-weighted droplet SSIM), droplet luminance ratio, and
the half-against-half floor each GT reported. Usage (repository root):

    .venv/bin/python docs/measurements/gt_agreement.py OUT -- [dropbench gt arguments]

e.g. `... /tmp/agree -- tire-spray --particles 10000 --shard-spp 64 --max-spp 2048`; add
`--gt-set sun=pathtraced` for the estimator it replaces. Prints one JSON line."""
import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))
from harness.score import droplet_metrics as dm  # noqa: E402

DROPBENCH = Path(sys.executable).with_name("dropbench")


def render(out: Path, name: str, seed: int, args) -> dict:
    t = time.perf_counter()
    p = subprocess.run([str(DROPBENCH), "gt", *args, "--gt-set", f"seed={seed}", "--results",
                        str(out), "--name", name, "--json"], capture_output=True, text=True)
    wall = time.perf_counter() - t
    if p.returncode not in (0, 1):
        sys.exit(p.stderr[-2000:])
    summary = json.loads(p.stdout)
    return {"dir": out / name, "wall_s": wall, "spp": summary["spp"],
            "converged": summary["converged"],
            "floor_droplets": (summary.get("floor") or {}).get("ssim_droplets")}


def coverage(gt_dir: Path) -> np.ndarray:
    return next(np.load(f) for f in sorted((gt_dir / "shards").glob("*/coverage.npy")))


def main():
    out, rest = Path(sys.argv[1]), sys.argv[sys.argv.index("--") + 1:]
    a, b = render(out, "seed-a", 0, rest), render(out, "seed-b", 500000, rest)
    ia, ib = (np.load(g["dir"] / "mean.npy") for g in (a, b))
    s = dm.region_scores(ib, ia, coverage(a["dir"]), with_flip=False)
    print(json.dumps({"args": rest, "a": {k: v for k, v in a.items() if k != "dir"},
                      "b": {k: v for k, v in b.items() if k != "dir"},
                      "ssim_cov": s["ssim_cov"], "radiance_ratio": s["radiance_ratio"]},
                     default=str))


if __name__ == "__main__":
    main()
