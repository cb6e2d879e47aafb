"""Does a GT carry the droplets' energy? Its coverage-weighted droplet luminance against a
brute-force GT's (`--gt-set sun=pathtraced`), with the brute force's 95 % interval from a
bootstrap over its shards (heavy-tailed: the interval is what its rare glints allow).
Usage (repository root), after rendering both with `dropbench gt`:

    .venv/bin/python docs/measurements/gt_energy.py GT_DIR BRUTE_FORCE_DIR

Prints one JSON line."""
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))
from harness.score import droplet_metrics as dm  # noqa: E402


def shards(gt_dir: Path) -> list[Path]:
    return sorted((gt_dir / "shards").glob("*/image.npy"))


def main():
    gt, bf = Path(sys.argv[1]), Path(sys.argv[2])
    cov = np.clip(next(np.load(f.with_name("coverage.npy")) for f in shards(gt)
                       if f.with_name("coverage.npy").exists()), 0, 1)

    def lum(img):
        return float((dm.luminance(img) * cov).sum() / cov.sum())
    new = lum(np.load(gt / "mean.npy"))
    per = np.array([lum(np.load(f)) for f in shards(bf)])       # linear: the mean's is theirs
    rng = np.random.default_rng(0)
    boot = per[rng.integers(0, len(per), (10000, len(per)))].mean(axis=1)
    lo, hi = np.percentile(boot, [2.5, 97.5])
    print(json.dumps({"gt": str(gt), "brute_force": str(bf), "shards": len(per),
                      "gt_luminance": new, "bf_luminance": float(per.mean()),
                      "bf_95": [float(lo), float(hi)], "ratio": new / float(per.mean()),
                      "inside": bool(lo <= new <= hi)}))


if __name__ == "__main__":
    main()
