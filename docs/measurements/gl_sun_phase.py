"""One droplet's sunlight in GL against the scattering angle (#33): gl-tess and gl-impostor,
sub-pixel (0.5 px, the level of detail's table, analytic coverage) and resolved (6 px, the
orders' splats), sun_model = physical and paper, against float64 geometric optics (the sun's
disc), Mie theory (miepython, 450-650 nm, the disc) and, for the rough sphere, the GT (Mitsuba,
sun = nee, exact sphere). All as intensity per irradiance and radius^2, no fitted scale.
Writes gl-sun-phase-rough<r>.csv and .png here. Usage (repository root):

    .venv/bin/python docs/measurements/gl_sun_phase.py [--rough 0.01] [--step 5] [--gt]
"""
import argparse
import csv
import math
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))
from backends.gl_impostor import GLImpostorBackend  # noqa: E402
from backends.gl_tess import GLTessBackend  # noqa: E402
from tests import sphere_optics as so  # noqa: E402
from tests.test_gl_sun_physics import N, SUN_DEG, intensity  # noqa: E402

HERE = Path(__file__).resolve().parent
CONFIGS = {  # column -> (backend, droplet radius px, settings)
    "tess_subpixel": (GLTessBackend, 0.5, {}),
    "impostor_subpixel": (GLImpostorBackend, 0.5, {}),
    "tess_resolved": (GLTessBackend, 6.0, {}),
    "impostor_resolved": (GLImpostorBackend, 6.0, {}),
    "paper_subpixel": (GLImpostorBackend, 0.5, {"sun_model": "paper"}),
    "paper_resolved": (GLTessBackend, 6.0, {"sun_model": "paper"}),
}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--rough", type=float, default=0.01)
    ap.add_argument("--step", type=float, default=5.0)
    ap.add_argument("--gt", action="store_true", help="also the GT (Mitsuba, sun = nee)")
    a = ap.parse_args()
    angles = np.arange(15.0, 165.0 + 1e-9, a.step)
    go = so.geometric_optics_disc(np.radians(angles), N, math.radians(SUN_DEG))
    fine = np.radians(np.arange(10.0, 170.0, 0.25))
    go_fine = so.geometric_optics_disc(fine, N, math.radians(SUN_DEG))
    mie_fine = so.mie_band(fine, N, 4000, math.radians(SUN_DEG))
    if a.gt:
        sys.path.insert(0, str(HERE))
        import sun_phase as gt_sweep
        gt_sweep.SUN_DEG = SUN_DEG
    rows = []
    t0 = time.time()
    for t, g in zip(angles, go):
        row = {"theta_deg": t, "geometric_optics": g,
               "mie": float(np.interp(math.radians(t), fine, mie_fine))}
        for name, (backend, r_px, st) in CONFIGS.items():
            row[name] = intensity(backend, t, r_px, rough=a.rough, **st)
        if a.gt:
            row["gt"] = gt_sweep.gt_intensity(t, a.rough)[0]
        rows.append(row)
        print(f"{t:6.1f}  " + "  ".join(f"{k} {v / g:.2f}" for k, v in row.items()
                                        if k not in ("theta_deg", "geometric_optics")),
              flush=True)
    print(f"{time.time() - t0:.0f} s")
    tag = f"rough{a.rough:g}"
    with open(HERE / f"gl-sun-phase-{tag}.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(8, 4.5))
    deg = np.degrees(fine)
    ax.semilogy(deg, mie_fine, lw=0.8, color="0.6", label="Mie (x = 4000, 450-650 nm, disc)")
    ax.semilogy(deg, go_fine, lw=0.9, color="k", label="geometric optics, p = 0-7, disc")
    ax.semilogy(angles, [r["tess_resolved"] for r in rows], "o", ms=4, mfc="none",
                label="GL physical, resolved (gl-tess)")
    ax.semilogy(angles, [r["impostor_subpixel"] for r in rows], "+", ms=6,
                label="GL physical, sub-pixel (gl-impostor)")
    ax.semilogy(angles, [r["paper_resolved"] for r in rows], "s", ms=3,
                label="GL sun_model = paper, resolved")
    ax.semilogy(angles, [r["paper_subpixel"] for r in rows], "x", ms=4,
                label="GL sun_model = paper, sub-pixel")
    if a.gt:
        ax.semilogy(angles, [r["gt"] for r in rows], "k.", ms=5, label="GT (Mitsuba, sun = nee)")
    ax.set_xlim(10, 170)
    ax.set_ylim(1e-3, 10)
    ax.set_xlabel("scattering angle (degrees)")
    ax.set_ylabel("intensity / (irradiance r^2)")
    ax.set_title(f"one water droplet, roughness {a.rough:g}, sun radius {SUN_DEG} deg")
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(HERE / f"gl-sun-phase-{tag}.png", dpi=110)


if __name__ == "__main__":
    main()
