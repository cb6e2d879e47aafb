"""One droplet's sunlight against the scattering angle: the reference (Mitsuba, sun = nee, its
rendered image summed) against float64 geometric optics by order and Mie theory (miepython),
all as intensity per unit irradiance and radius^2 (no fitted scale). Writes
sun-phase-<tag>.csv and .png here. Usage (repository root):

    .venv/bin/python docs/measurements/sun_phase.py [--rough 0.01] [--step 5]
"""
import argparse
import csv
import math
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))
from backends.mitsuba.backend import MitsubaBackend  # noqa: E402
from scenes.model import Camera, Droplets, Environment, Material, Scene, Sun  # noqa: E402
from tests import sphere_optics as so  # noqa: E402

HERE = Path(__file__).resolve().parent
N = 1.333
SUN_DEG = 0.25
RES, FOV, DIST, R_PX = 32, 20.0, 2.0, 0.02      # a sub-pixel droplet (r = 4 mm at 2 m)


def gt_intensity(theta_deg, rough, sun="nee", spp=64):
    cam = Camera(position=(0, 0, DIST), target=(0, 0, 0), fov_y_deg=FOV, resolution=(RES, RES),
                 near=0.01)
    r = 0.004
    th = math.radians(theta_deg)
    scene = Scene("one", cam, Droplets(np.zeros((1, 3)), np.array([r])),
                  sun=Sun(direction=(math.sin(th), 0.0, math.cos(th)), irradiance=(1.0, 1.0, 1.0),
                          angular_radius_deg=SUN_DEG),
                  environment=Environment(type="none"),
                  material=Material(roughness=rough, absorption=(0.0, 0.0, 0.0)))
    b = MitsubaBackend()
    b.prepare(scene, b.settings({"coverage_spp": 0, "geometry": "exact", "sun": sun, "spp": spp}))
    img = b.render().image
    b.close()
    s = 2 * math.tan(math.radians(FOV) / 2) / RES
    return float(img.mean(-1).sum()) * s * s * (DIST - r) ** 2 / (r * r), b.counts


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--rough", type=float, default=0.01)
    ap.add_argument("--step", type=float, default=5.0)
    a = ap.parse_args()
    angles = np.arange(15.0, 165.0 + 1e-9, a.step)
    edges = np.radians(np.arange(0, 180.0001, 0.25))
    centres = 0.5 * (edges[1:] + edges[:-1])
    go = sum(so.geometric_optics(edges, p, N, True) for p in range(6))
    go = so.smooth(centres, go, math.radians(SUN_DEG))
    mie_curve = so.mie_band(centres, N, 4000, math.radians(SUN_DEG))
    rows = []
    for t in angles:
        gt, counts = gt_intensity(t, a.rough)
        k = int(math.radians(t) / (math.pi / len(centres)))
        rows.append({"theta_deg": t, "gt": gt, "geometric_optics": go[k], "mie": mie_curve[k],
                     "gt_over_go": gt / go[k], "gt_over_mie": gt / mie_curve[k],
                     "sun_orders": counts.get("sun_orders")})
        print(f"{t:6.1f}  GT {gt:.5f}  GO {go[k]:.5f}  Mie {mie_curve[k]:.5f}  "
              f"GT/GO {gt / go[k]:.3f}  GT/Mie {gt / mie_curve[k]:.3f}", flush=True)
    sel = (centres > math.radians(130)) & (centres < math.radians(150))
    fine = np.arange(136.0, 141.01, 0.25)
    gt_fine = [gt_intensity(t, a.rough)[0] for t in fine]
    print(f"primary bow: Mie {math.degrees(centres[sel][np.argmax(mie_curve[sel])]):.2f} deg, "
          f"GO {math.degrees(centres[sel][np.argmax(go[sel])]):.2f} deg, "
          f"reference {fine[int(np.argmax(gt_fine))]:.2f} deg (0.25 deg steps)")
    tag = f"rough{a.rough:g}"
    with open(HERE / f"sun-phase-{tag}.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(8, 4.5))
    ax.semilogy(np.degrees(centres), mie_curve, lw=0.8,
                label="Mie (x = 4000 at 550 nm, 450-650 nm, the sun's disc)")
    ax.semilogy(np.degrees(centres), go, lw=0.8, label="geometric optics, p = 0-5")
    ax.semilogy(angles, [r["gt"] for r in rows], "ko", ms=4,
                label=f"reference, sun = nee (roughness {a.rough:g})")
    ax.set_xlim(10, 170)
    ax.set_ylim(3e-3, 10)
    ax.set_xlabel("scattering angle (degrees)")
    ax.set_ylabel("intensity / (irradiance r^2)")
    ax.legend()
    fig.tight_layout()
    fig.savefig(HERE / f"sun-phase-{tag}.png", dpi=110)


if __name__ == "__main__":
    main()
