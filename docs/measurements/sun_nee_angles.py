"""The GT's sun estimator (sun = nee) against brute force (sun = pathtraced) per droplet, at
scattering angles over 15-165 deg: tests/test_sun_nee.py's two resolved droplets (6 and 10 px,
roughness 0.1, absorbing, a 2 deg sun, black sky, 40 x 40), brute force 6 seeds x 4096 spp.
Usage (repository root):

    .venv/bin/python docs/measurements/sun_nee_angles.py OUT.csv [ANGLES [NEE_SPP]]

ANGLES: comma-separated degrees (default 15,35,60,85,110,135,142,150,165); NEE_SPP: the new
estimator's samples per pixel (default 64, the test's)."""
import csv
import math
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))
from tests.test_sun_nee import _droplet_light, _render, _scene  # noqa: E402

SEEDS, SPP = 6, 4096


def main():
    out = Path(sys.argv[1])
    angles = [float(a) for a in (sys.argv[2] if len(sys.argv) > 2 else
                                 "15,35,60,85,110,135,142,150,165").split(",")]
    nee_spp = int(sys.argv[3]) if len(sys.argv) > 3 else 64
    rows = []
    for th in angles:
        s = _scene(th)
        nee = _droplet_light(_render(s, sun="nee", spp=nee_spp, sun_polarisation="rgb"), s)
        bf = np.array([_droplet_light(_render(s, sun="pathtraced", spp=SPP, seed=k), s)
                       for k in range(SEEDS)])
        mean, half = bf.mean(0), 1.96 * bf.std(0, ddof=1) / math.sqrt(SEEDS)
        for i, r_px in enumerate((6, 10)):
            rows.append({"theta_deg": th, "radius_px": r_px, "nee_spp": nee_spp, "nee": nee[i], "brute_force": mean[i],
                         "bf_95_half": half[i], "ratio": nee[i] / mean[i] if mean[i] else None})
            print(rows[-1], flush=True)
    with open(out, "w", newline="") as f:
        w = csv.DictWriter(f, rows[0].keys())
        w.writeheader()
        w.writerows(rows)


if __name__ == "__main__":
    main()
