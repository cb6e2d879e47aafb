"""What Mitsuba's polarised variant gives for a droplet's orders (#32): parallel light at one
smooth water sphere traced in `llvm_ad_mono_polarized`, each ray's Stokes state carried
through Mitsuba's own Mueller matrices (the `dielectric` BSDF, to_world_mueller), split at every
interface as sun_nee._trace splits; the light of each order binned by scattering angle.
Against it: the same rays' unpolarised weights (the product of the Mueller matrices' [0, 0]:
Fresnel averaged at each interface, what RGB mode computes), float64 geometric optics per
polarisation and averaged (tests/sphere_optics.py), and the orders table's polarisation
correction (sun_nee.polarisation_ratio, sun_polarisation = fresnel).
Also asks whether the scene's droplet BSDF (`roughdielectric`) is polarised in that variant.

    DRJIT_LIBLLVM_PATH=... .venv/bin/python docs/measurements/polarised_variant.py [RAYS_LOG2]

Prints a table (markdown) of window ratios."""
import math
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))
IOR = 1.333
WINDOWS = {0: [(20, 40), (60, 80), (100, 120)], 1: [(20, 40), (60, 70), (70, 80)],
           2: [(145, 150), (150, 160), (160, 170)], 3: [(100, 110), (110, 120), (120, 128)]}


def trace(mi, n, seed=0):
    import drjit as dr
    from scipy.stats import qmc
    scene = mi.load_dict({"type": "scene", "s": {"type": "sphere", "bsdf": {
        "type": "dielectric", "int_ior": IOR, "ext_ior": 1.0}}})
    bsdf = scene.shapes()[0].bsdf()
    q = qmc.Sobol(2, scramble=True, seed=seed).random(n)
    rho, a = np.sqrt(q[:, 0]), q[:, 1] * 2 * math.pi
    o = np.stack([rho * np.cos(a), rho * np.sin(a), np.full(n, -2.0)], 1)
    ray = mi.Ray3f(mi.Point3f(*o.T.astype(np.float32)), mi.Vector3f(0, 0, 1))
    w = np.full(n, math.pi / n)                   # unit irradiance on the unit disc
    row = np.zeros((n, 4))
    row[:, 0] = 1.0                               # e0^T: unpolarised in, intensity out
    unpol = np.ones(n)
    ctx = {}
    for name, flag in (("R", mi.BSDFFlags.DeltaReflection), ("T", mi.BSDFFlags.DeltaTransmission)):
        ctx[name] = mi.BSDFContext()
        ctx[name].type_mask = int(flag)
    alive = np.ones(n, bool)
    out = {p: ([], [], []) for p in range(4)}     # theta, polarised weight, unpolarised weight

    def mueller(c, si, hit):
        bs, m = bsdf.sample(c, si, mi.Float(0.5), mi.Point2f(0.5, 0.5), mi.Bool(hit))
        # valid for light arriving along -wo and leaving along wi (Mitsuba's convention: a
        # camera path). A ray of this trace runs the other way; for unpolarised light in and
        # intensity out the reversed chain's [0, 0] is the same (reciprocity), so the rows
        # multiply in this trace's order: row <- row @ M_world
        m = si.to_world_mueller(m, -bs.wo, si.wi)
        M = np.array([[np.array(m[i, j]).ravel() for j in range(4)] for i in range(4)])
        return si.to_world(bs.wo), np.moveaxis(M, -1, 0)       # (n, 4, 4)

    for p in range(4):
        si = scene.ray_intersect(ray, mi.Bool(alive))
        hit = np.array(si.is_valid()) & alive
        wo_out, m_out = mueller(ctx["R" if p == 0 else "T"], si, hit)
        wo_in, m_in = mueller(ctx["T" if p == 0 else "R"], si, hit)
        d = np.array(wo_out, np.float64).T
        r_out = np.einsum("ni,nij->nj", row, m_out)
        keep = hit & (m_out[:, 0, 0] > 0)
        out[p][0].append(np.arccos(np.clip(d[keep, 2], -1, 1)))
        out[p][1].append((w * r_out[:, 0])[keep])
        out[p][2].append((w * unpol * m_out[:, 0, 0])[keep])
        row = np.einsum("ni,nij->nj", row, m_in)
        unpol = unpol * m_in[:, 0, 0]
        alive = hit & (m_in[:, 0, 0] > 0)
        ray = si.spawn_ray(wo_in)
        dr.eval(ray)
    return {p: tuple(np.concatenate(x) for x in v) for p, v in out.items()}


def rough_mueller(mi):
    """roughdielectric's Mueller matrix for one sample in this variant (is anything off [0, 0]?)."""
    scene = mi.load_dict({"type": "scene", "s": {"type": "sphere", "bsdf": {
        "type": "roughdielectric", "int_ior": IOR, "ext_ior": 1.0, "alpha": 0.01}}})
    bsdf = scene.shapes()[0].bsdf()
    ray = mi.Ray3f(mi.Point3f(0.6, 0.0, -2.0), mi.Vector3f(0, 0, 1))
    si = scene.ray_intersect(ray)
    _, m = bsdf.sample(mi.BSDFContext(), si, mi.Float(0.3), mi.Point2f(0.4, 0.6))
    M = np.array([[np.array(m[i, j]).ravel()[0] for j in range(4)] for i in range(4)])
    return M


def main():
    import mitsuba as mi
    mi.set_variant("llvm_ad_mono_polarized")
    from tests import sphere_optics as so
    from backends.mitsuba.sun_nee import polarisation_ratio
    n = 1 << int(sys.argv[1] if len(sys.argv) > 1 else 20)
    res = trace(mi, n)
    print(f"Mitsuba {mi.__version__} {mi.variant()}, {n} rays, smooth dielectric, ior {IOR}\n")
    print("| order | window (deg) | polarised / unpolarised (Mitsuba) | geometric optics "
          "pol / avg | table correction | Mitsuba polarised / GO polarised |")
    print("|---|---|---|---|---|---|")
    for p, wins in WINDOWS.items():
        theta, wp, wu = res[p]
        for lo, hi in wins:
            sel = (theta >= math.radians(lo)) & (theta < math.radians(hi))
            edges = np.radians([lo, hi])
            go_pol = so.geometric_optics(edges, p, IOR, polarised=True)[0]
            go_avg = so.geometric_optics(edges, p, IOR, polarised=False)[0]
            # the table's correction: the per-ray ratio at each ray's entry angle, its weights
            i = np.linspace(0, math.pi / 2, 200_001)[1:-1]
            th = np.arccos(np.cos(so.deflection(p, i, IOR)))
            s = (th >= edges[0]) & (th < edges[1])
            wgt = np.sin(i) * np.cos(i) * so.order_weight(p, i, IOR, polarised=False)
            corr = float((wgt[s] * polarisation_ratio(np.full(s.sum(), p), np.cos(i[s]),
                                                       IOR)).sum() / wgt[s].sum())
            solid = 2 * math.pi * (math.cos(edges[0]) - math.cos(edges[1]))
            print(f"| {p} | {lo}-{hi} | {wp[sel].sum() / wu[sel].sum():.4f} | "
                  f"{go_pol / go_avg:.4f} | {corr:.4f} | "
                  f"{wp[sel].sum() / solid / go_pol:.4f} |")
    M = rough_mueller(mi)
    off = float(np.abs(M - np.diag(np.diag(M))).max())
    print(f"\nroughdielectric (alpha 0.01) in {mi.variant()}: Mueller diagonal "
          f"{np.round(np.diag(M), 4).tolist()}, largest off-diagonal {off:.2e}")


if __name__ == "__main__":
    main()
