"""The sun through the first droplet, by order, found instead of sampled (sun = 'nee').

A path tracer meets a droplet's sun glint only by chance: each order p (p = 0 reflection,
p = 1 straight through, p = 2 the primary rainbow, ...) leaves the droplet toward the camera
from one small spot, ~1e-4 of its disc, so every hit is a rare, huge sample. For a sphere and
a distant sun the spot and its light are fixed by the view and the sun (van de Hulst), so this
module computes them once per droplet and splats them, and the integrator (dropletpath) leaves
out exactly those paths: the ones that met only their first droplet and reach the sun after
p <= P internal chords.

The magnitudes are Mitsuba's own (`measure`): parallel sun rays, their directions spread over
the sun's disc, are traced at one isolated unit sphere with the scene's droplet BSDF
(roughness and Fresnel as the path tracer has them). Each ray that leaves is binned by order,
branch (the two rays that meet at a rainbow) and scattering angle, with its internal path
length (absorption is applied per droplet and channel, exp(-chi r L)) and its entry and exit
points. RGB mode averages Fresnel over polarisations at each interface; with polarisation =
'fresnel' each ray's weight is corrected by the float64 ratio of the per-polarisation product
to the averaged one (it matters for p = 3: the secondary bow). Visibility toward the sun (from
the entry point) and toward the camera (from the exit point) is traced by Mitsuba in the
rendered scene."""
from __future__ import annotations

import math
import os
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from .arrays import columns, flat

MAX_ORDER = 12              # chords traced; what is still inside after them is dropped
MIN_ORDERS = 3              # orders carried at least (p = 0 ... 3) ...
REMAINDER = 0.005           # ... and more until the energy left in the higher ones is below this
SMOOTH_FROM = 4             # orders from here on are grazing rays, few and so noisy: their
SMOOTH_BINS = 7             # table is a moving average over this many bins (2.6 degrees)
THIN = 4                    # ... and are traced with 1/THIN of the rays (their power x THIN):
                            # ~2 % of the light, and every ray through them was half a
                            # table's time
POLARISED_ORDERS = 3        # the per-polarisation correction up to p = 3 (the secondary bow);
                            # higher orders are grazing rays whose ratio grows as 2^p where a
                            # rough surface mixes the polarisations: Fresnel as the path tracer
BINS = 480                  # scattering angle 0 ... 180 degrees in 0.375 degree bins
SPREAD = 16                 # bins of where on the sphere the light leaves, across its direction
RAYS = 1 << 21
STOP = 1e-4                 # the trace ends once the power still inside is below this share
# planted faults, for the tests that must fail with them: 'fresnel' (every reflectance 10 %
# high), 'order1' (p = 1 dropped), 'visibility' (no visibility test), 'nearfield' (FarField
# reads every droplet as if seen from far away)
FAULT = "DROPBENCH_SUN_FAULT"


@dataclass(frozen=True)
class Table:
    """Per order p, branch b and scattering-angle bin, for a unit sphere under unit irradiance:
    intensity (W/sr), split by where the light leaves along e_theta (the direction the
    scattering angle grows in: a camera at distance d from a droplet of radius r sees the
    light that left from x at the angle theta - (r/d) x.e_theta, which matters for resolved
    droplets, r/d ~ 0.01 rad, on a steep phase function); mean internal path length (radii);
    mean exit and entry points on the unit sphere in the frame (u: the light's travel
    direction, e_phi: toward the exit direction's side, e_perp = u x e_phi)."""
    orders: int                 # P: orders 0 ... P are carried
    intensity: np.ndarray       # (P + 1, 2, SPREAD, BINS)
    chord: np.ndarray           # (P + 1, 2, BINS)
    exit: np.ndarray            # (P + 1, 2, BINS, 3)
    entry: np.ndarray           # (P + 1, 2, BINS, 3)
    remainder: float            # share of the scattered energy in orders above P
    scattered: float            # total scattered power of the unit sphere (pi when lossless)
    near: np.ndarray            # (P + 1, 2, KAPPAS, BINS): near_field at KAPPA_AXIS (kept
                                # with the table: a second per process to compute)


def fresnel_sp(cos_i: np.ndarray, eta: float):
    """Reflectances (R_s, R_p) of a smooth interface from outside (float64)."""
    sin_t = np.sqrt(np.clip(1 - cos_i ** 2, 0, 1)) / eta
    cos_t = np.sqrt(np.clip(1 - sin_t ** 2, 0, 1))
    rs = (cos_i - eta * cos_t) / (cos_i + eta * cos_t)
    rp = (eta * cos_i - cos_t) / (eta * cos_i + cos_t)
    return rs ** 2, rp ** 2


def polarisation_ratio(p: np.ndarray, cos_i: np.ndarray, eta: float, polarised=True,
                       scale=1.0) -> np.ndarray:
    """Order p's Fresnel product per polarisation, averaged (polarised=False: of the averaged
    interfaces), with every reflectance times `scale` (a planted fault), over the product of
    the averaged interfaces (what RGB mode computes)."""
    rs, rp = fresnel_sp(cos_i, eta)
    ra = 0.5 * (rs + rp)
    if not polarised:
        rs = rp = ra
    rs, rp = np.minimum(rs * scale, 1), np.minimum(rp * scale, 1)
    q = np.maximum(p - 1, 0)
    pol = np.where(p == 0, 0.5 * (rs + rp),
                   0.5 * ((1 - rs) ** 2 * rs ** q + (1 - rp) ** 2 * rp ** q))
    avg = np.where(p == 0, ra, (1 - ra) ** 2 * ra ** q)
    return pol / np.maximum(avg, 1e-300)


def caustic_cos(p: int, eta: float) -> float | None:
    """cos of the entry angle whose order-p ray is the rainbow ray (extremal deflection)."""
    if p < 2:
        return None
    c2 = (eta * eta - 1) / (p * p - 1)
    return math.sqrt(c2) if 0 < c2 < 1 else None


def _launch(mi, n, sun_radius, seed):
    """n rays along +z through a disc of radius 1.05 at z = -2, directions uniform over the
    sun's cone; weight per ray: its share of the power of unit irradiance on that disc. Origin
    and direction come from a scrambled Sobol sequence: how many rays a scattering-angle bin
    gets is then nearly exact, and the table's noise is the roughness's alone."""
    from scipy.stats import qmc
    q = qmc.Sobol(4, scramble=True, seed=seed).random(n)
    area = math.pi * 1.05 ** 2
    rho = np.sqrt(q[:, 0]) * 1.05
    a = q[:, 1] * 2 * math.pi
    cos_g = 1 - q[:, 2] * (1 - math.cos(sun_radius))
    sin_g = np.sqrt(1 - cos_g ** 2)
    b = q[:, 3] * 2 * math.pi
    d = np.stack([sin_g * np.cos(b), sin_g * np.sin(b), cos_g], 1)
    o = np.stack([rho * np.cos(a), rho * np.sin(a), np.full(n, -2.0)], 1)
    w = area / n * cos_g / cos_g.mean()
    return mi.Ray3f(columns(mi.Point3f, o), columns(mi.Vector3f, d)), w


class _Bins:
    """Sums per (order, branch, scattering-angle bin) of the power that leaves the sphere, and
    of power x internal length, exit point, entry point (in the frame of the exit direction)."""

    def __init__(self, ior, polarisation, fresnel_scale=1.0):
        self.ior, self.pol, self.scale = ior, polarisation, fresnel_scale
        self.size = (MAX_ORDER + 1) * 2 * BINS
        self.sums = {k: np.zeros(self.size) for k in ("w", "w_pol", "len", "ex0", "ex1", "ex2",
                                                         "en0", "en1", "en2")}
        self.spread = np.zeros((MAX_ORDER + 1) * 2 * SPREAD * BINS)

    def add(self, p, w, length, cos_in, exit_p, entry_p, d):
        """Order p's leaving light; points and directions as (3, m) arrays (one contiguous
        row a component: a trace's 2^21 rays are binned at memory speed)."""
        c = caustic_cos(p, self.ior)
        branch = (cos_in < c).astype(np.int64) if c is not None else np.zeros(len(w), np.int64)
        theta = np.arccos(np.clip(d[2], -1, 1))
        b = np.minimum((theta / math.pi * BINS).astype(np.int64), BINS - 1)
        idx = (p * 2 + branch) * BINS + b
        side = d[:2] / np.maximum(np.sqrt(d[0] * d[0] + d[1] * d[1]), 1e-12)
        pol = self.pol and p <= POLARISED_ORDERS
        wp = (w * polarisation_ratio(np.full(len(w), p), cos_in, self.ior, pol, self.scale)
              if pol or self.scale != 1 else w)
        parts = {"w": w, "w_pol": wp, "len": wp * length}
        along = {}
        for name, x in (("ex", exit_p), ("en", entry_p)):
            along[name] = x[0] * side[0] + x[1] * side[1]
            coords = (x[2], along[name], side[0] * x[1] - side[1] * x[0])
            for j, c_j in enumerate(coords):
                parts[f"{name}{j}"] = wp * c_j
        for k, v in parts.items():
            self.sums[k] += np.bincount(idx, v, self.size)
        x_theta = np.cos(theta) * along["ex"] - np.sin(theta) * exit_p[2]
        j = np.clip(((x_theta + 1) / 2 * SPREAD).astype(np.int64), 0, SPREAD - 1)
        self.spread += np.bincount(((p * 2 + branch) * SPREAD + j) * BINS + b, wp,
                                   len(self.spread))


def _trace(mi, bsdf_dict, sun_radius, n, seed, bins: _Bins) -> float:
    """Wavefront trace at the unit sphere, split at every interface (the reflected and the
    transmitted ray both go on, each with its share): every ray adds to every order, so no
    Fresnel choice adds noise. The light that leaves goes into `bins`; returns the power still
    inside after MAX_ORDER chords."""
    import drjit as dr
    from scipy.stats import qmc
    scene = mi.load_dict({"type": "scene", "drop": {"type": "sphere", "bsdf": bsdf_dict}})
    bsdf = scene.shapes()[0].bsdf()
    rng = np.random.default_rng(seed)
    ray, w = _launch(mi, n, sun_radius, seed)
    lobes = {name: mi.BSDFContext() for name in "RT"}
    lobes["R"].type_mask, lobes["T"].type_mask = (int(mi.BSDFFlags.Reflection),
                                                  int(mi.BSDFFlags.Transmission))
    alive = np.ones(n, bool)
    length = np.zeros(n)
    cos_in, entry = None, None

    def sample(ctx, si, hit):
        # each interface's samples a scrambled Sobol set, shuffled over the rays (padded
        # QMC): stratified as a set, independent of the origin's point
        q = qmc.Sobol(3, scramble=True, seed=rng).random(n).astype(np.float32).T.copy()
        order = rng.permutation(n)
        q = [np.take(c, order) for c in q]              # per component: contiguous gathers
        bs, bw = bsdf.sample(ctx, si, mi.Float(q[0]), mi.Point2f(q[1], q[2]), mi.Bool(hit))
        wo, bw0 = si.to_world(bs.wo), bw[0]
        dr.eval(wo, bw0)          # one kernel for both (each read alone would run one)
        return wo, np.where(hit, np.array(bw0, np.float64), 0.0)

    for chords in range(MAX_ORDER + 1):
        if chords == SMOOTH_FROM and n >= THIN << 12:
            # a prefix of the launch's Sobol sequence: still stratified over the disc and
            # the sun's cone; the interfaces' shuffled samples so far are a random subset
            n //= THIN
            ray = mi.Ray3f(columns(mi.Point3f, np.array(ray.o)[:, :n].T),
                           columns(mi.Vector3f, np.array(ray.d)[:, :n].T))
            w, alive, length = w[:n] * THIN, alive[:n], length[:n]
            cos_in, entry = cos_in[:n], entry[:, :n]
        si = scene.ray_intersect(ray, mi.Bool(alive))
        dr.eval(si)         # traced once: each read of a field not yet evaluated traces again
        hit = np.array(si.is_valid()) & alive
        p_hit = np.array(si.p, np.float64)                  # (3, n) as every vector here
        if chords == 0:
            cos_in = np.abs(np.sum(np.array(ray.d, np.float64) * np.array(si.n), 0))
            entry = p_hit
        else:
            length += np.where(hit, np.array(si.t, np.float64), 0.0)
        # outside (the entry) the reflection leaves; inside, the transmission does
        wo_out, w_out = sample(lobes["R" if chords == 0 else "T"], si, hit)
        wo_in, w_in = sample(lobes["T" if chords == 0 else "R"], si, hit)
        out = hit & (w_out > 0)
        bins.add(chords, (w * w_out)[out], length[out], cos_in[out], p_hit[:, out],
                 entry[:, out], np.array(wo_out, np.float64)[:, out])
        w = w * w_in
        alive = hit & (w > 0)
        ray = si.spawn_ray(wo_in)
        dr.eval(ray)
        if w[alive].sum() < STOP * math.pi:
            break
    return float(w[alive].sum())


@lru_cache(maxsize=8)
def measure(mi, bsdf_key: str, ior: float, sun_radius: float, polarisation: bool,
            rays: int = RAYS, seed: int = 0, fault: str = "") -> Table:
    """The table for the droplet BSDF whose dict is json `bsdf_key`, measured by Mitsuba."""
    import json
    bins = _Bins(ior, polarisation, 1.1 if fault == "fresnel" else 1.0)
    lost = _trace(mi, json.loads(bsdf_key), sun_radius, rays, seed, bins)
    S = {k: v.reshape(MAX_ORDER + 1, 2, BINS) for k, v in bins.sums.items()}
    per_order = S["w"].sum(axis=(1, 2))          # as the path tracer has them: P from these
    total = per_order.sum() + lost
    beyond = total - np.cumsum(per_order)
    below = np.flatnonzero(beyond <= REMAINDER * total)
    P = int(max(MIN_ORDERS, below[0] if len(below) else MAX_ORDER))
    power = S["w_pol"][:P + 1]
    safe = np.maximum(power, 1e-300)

    def point(name):
        x = np.stack([S[f"{name}{j}"][:P + 1] for j in range(3)], -1) / safe[..., None]
        return x / np.maximum(np.linalg.norm(x, axis=-1, keepdims=True), 1e-12)

    edges = np.linspace(0, math.pi, BINS + 1)
    solid = 2 * math.pi * (np.cos(edges[:-1]) - np.cos(edges[1:]))
    spread = bins.spread.reshape(MAX_ORDER + 1, 2, SPREAD, BINS)[:P + 1].copy()
    if P >= SMOOTH_FROM:
        from scipy.ndimage import uniform_filter1d
        spread[SMOOTH_FROM:] = uniform_filter1d(spread[SMOOTH_FROM:], SMOOTH_BINS, axis=-1,
                                                mode="nearest")
    intensity = spread / solid
    return Table(P, intensity, np.where(power > 0, S["len"][:P + 1] / safe, 0.0),
                 point("ex"), point("en"), float(beyond[P] / total), float(total),
                 near_field(intensity, KAPPA_AXIS))


def cached_table(mi, bsdf_key: str, ior: float, sun_radius: float, polarisation: bool,
                 rays: int = RAYS) -> Table:
    """measure(), kept on disk (DROPBENCH_TABLE_CACHE, default ~/.cache/dropbench/sun-tables)
    under a key of its arguments, Mitsuba's version and variant and this file's source: a
    table depends on nothing else, so every GT, shard and test of one material shares it,
    and one process measures it while the others that need it wait."""
    import hashlib
    from pathlib import Path
    from scenes import atomic
    src = Path(__file__).read_bytes()
    fault = os.environ.get(FAULT, "")
    fault = fault if fault == "fresnel" else ""          # the only fault in the trace
    key = hashlib.sha256(repr((bsdf_key, ior, sun_radius, polarisation, rays, mi.__version__,
                               mi.variant(), hashlib.sha256(src).hexdigest(), fault)).encode())
    root = Path(os.environ.get("DROPBENCH_TABLE_CACHE",
                               Path.home() / ".cache" / "dropbench" / "sun-tables"))
    return atomic.made_once(
        root / f"{key.hexdigest()[:24]}.npz", _load_table,
        lambda: measure(mi, bsdf_key, ior, sun_radius, polarisation, rays, fault=fault),
        lambda f, t: atomic.write(f, lambda fh: np.savez(
            fh, **{k: getattr(t, k) for k in Table.__dataclass_fields__})))


def _load_table(f) -> Table:
    with np.load(f) as z:
        return Table(int(z["orders"]), z["intensity"], z["chord"], z["exit"], z["entry"],
                     float(z["remainder"]), float(z["scattered"]), z["near"])


def _interp(table_row: np.ndarray, theta: np.ndarray) -> np.ndarray:
    """Linear in theta between bin centres (rows: (..., BINS))."""
    x = theta / math.pi * BINS - 0.5
    i0 = np.clip(np.floor(x).astype(np.int64), 0, BINS - 1)
    i1 = np.clip(i0 + 1, 0, BINS - 1)
    t = np.clip(x - i0, 0, 1)
    return table_row[..., i0] * (1 - t) + table_row[..., i1] * t


@dataclass
class Glints:
    """Every (droplet, order, branch) with light toward the camera, before visibility."""
    exit: np.ndarray         # (M, 3) world points the light leaves from toward the camera
    entry: np.ndarray        # (M, 3) where the sunlight enters
    normal_exit: np.ndarray
    normal_entry: np.ndarray
    offset: np.ndarray       # (M,) how far outside the droplet a visibility ray starts
    radiance: np.ndarray     # (M, 3) added to the pixel the exit point falls in
    pixel: np.ndarray        # (M, 2) int (x, y)
    order: np.ndarray        # (M,)
    radius: np.ndarray       # (M,) the droplet's
    chord: np.ndarray        # (M,) the internal path's length, in radii


def _frame(u, v):
    """Scattering angle and the frame (e_phi, e_perp) of light travelling along u that leaves
    toward v (rows)."""
    cos_t = np.clip(v @ u, -1, 1)
    e_phi = v - cos_t[:, None] * u
    norm = np.linalg.norm(e_phi, axis=1, keepdims=True)
    any_perp = np.cross(u, [1.0, 0, 0] if abs(u[0]) < 0.9 else [0, 1.0, 0])
    e_phi = np.where(norm > 1e-9, e_phi / np.maximum(norm, 1e-12),
                     any_perp / np.linalg.norm(any_perp))
    return np.arccos(cos_t), e_phi, np.cross(u, e_phi)


X_SPREAD = (np.arange(SPREAD) + 0.5) / SPREAD * 2 - 1      # the spread bins' centres


def _order(table, p, b, theta, kappa, u, e_phi, e_perp):
    """Order p, branch b of every droplet seen at `theta` from a distance of 1/kappa radii:
    intensity per unit irradiance and radius^2 (W/sr), internal length (radii), exit and
    entry normals."""
    f = sum(_interp(table.intensity[p, b, j], theta - kappa * X_SPREAD[j])
            for j in range(SPREAD))
    k = np.minimum((theta / math.pi * BINS).astype(np.int64), BINS - 1)

    def world(points):
        x = points[p, b, k]
        n = x[:, :1] * u + x[:, 1:2] * e_phi + x[:, 2:3] * e_perp
        return n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)

    return f, _interp(table.chord[p, b], theta), world(table.exit), world(table.entry)


def glints(scene, table: Table, offset_frac: np.ndarray) -> Glints:
    """Each droplet's orders toward the camera: where they leave, how bright their pixel gets
    (box filter: the light's irradiance at the camera over the pixel's solid angle)."""
    cam, d, sun, m = scene.camera, scene.droplets, scene.sun, scene.material
    C, R = d.centers.astype(np.float64), d.radii.astype(np.float64)
    o = np.asarray(cam.position, np.float64)
    u = np.asarray(sun.direction, np.float64)
    u /= np.linalg.norm(u)
    E, chi = np.asarray(sun.irradiance, np.float64), np.asarray(m.absorption, np.float64)
    fault = os.environ.get(FAULT, "")

    v = o - C
    dist = np.linalg.norm(v, axis=1)
    theta, e_phi, e_perp = _frame(u, v / dist[:, None])
    kappa = R / dist
    cols = {k: [] for k in ("exit", "entry", "ne", "nn", "off", "rad", "order", "r", "len")}
    for p in range(table.orders + 1):
        if fault == "order1" and p == 1:
            continue
        for b in (0, 1):
            f, L, ne, nn = _order(table, p, b, theta, kappa, u, e_phi, e_perp)
            I = R ** 2 * f
            on = I > 0
            if not on.any():
                continue
            cols["exit"].append(C[on] + R[on, None] * ne[on])
            cols["entry"].append(C[on] + R[on, None] * nn[on])
            cols["ne"].append(ne[on])
            cols["nn"].append(nn[on])
            cols["off"].append(R[on] * offset_frac[on])
            cols["rad"].append(E * I[on, None] * np.exp(-chi * (R[on] * L[on])[:, None]))
            cols["order"].append(np.full(int(on.sum()), p))
            cols["r"].append(R[on])
            cols["len"].append(L[on])
    if not cols["exit"]:
        z = np.zeros((0, 3))
        return Glints(z, z, z, z, np.zeros(0), z, np.zeros((0, 2), np.int64), np.zeros(0, int),
                      np.zeros(0), np.zeros(0))
    g = {k: np.concatenate(v) for k, v in cols.items()}
    X = g["exit"]
    pix, view = cam.project(X), cam.to_view(X)
    dist2 = np.sum((X - o) ** 2, 1)
    w, h = cam.resolution
    s = 2 * math.tan(math.radians(cam.fov_y_deg) / 2) / h          # pixel size at z = 1
    cos_psi = np.clip(-view[:, 2] / np.sqrt(dist2), 1e-6, 1)
    rad = g["rad"] / (dist2 * s * s * cos_psi ** 3)[:, None]
    keep = (pix[:, 2] > cam.near) & (pix[:, 2] < cam.far) & (pix[:, 0] >= 0) & \
        (pix[:, 0] < w) & (pix[:, 1] >= 0) & (pix[:, 1] < h)
    return Glints(X[keep], g["entry"][keep], g["ne"][keep], g["nn"][keep], g["off"][keep],
                  rad[keep], np.floor(pix[keep, :2]).astype(np.int64), g["order"][keep],
                  g["r"][keep], g["len"][keep])


def visible(mi, g: Glints, camera_pos, to_sun, camera_scene, sun_scene) -> np.ndarray:
    """Whether each glint's exit point sees the camera (in the rendered scene), its entry
    point sees the sun and its path inside the droplet is clear (in `sun_scene`: the rendered
    one, the occluder-free one of the envonly ablation, or None: nothing blocks the sun, the
    isolated ablation)."""
    if os.environ.get(FAULT, "") == "visibility" or len(g.exit) == 0:
        return np.ones(len(g.exit), bool)
    o = g.exit + g.normal_exit * g.offset[:, None]
    to_cam = np.asarray(camera_pos, np.float64) - o
    dist = np.linalg.norm(to_cam, axis=1)
    ray = mi.Ray3f(columns(mi.Point3f, o), columns(mi.Vector3f, to_cam / dist[:, None]))
    ray.maxt = flat(mi.Float, dist * (1 - 1e-5))
    seen = ~np.array(camera_scene.ray_test(ray))
    if sun_scene is not None:
        s = g.entry + g.normal_entry * g.offset[:, None]
        sd = np.broadcast_to(np.asarray(to_sun, np.float32), s.shape)
        lit = ~np.array(sun_scene.ray_test(mi.Ray3f(columns(mi.Point3f, s),
                                                    columns(mi.Vector3f, sd))))
        seen &= lit & _chords_clear(mi, g, sun_scene)
    return seen


def _chords_clear(mi, g: Glints, scene) -> np.ndarray:
    """Whether the chords inside each glint's droplet meet nothing (an occluder the droplet
    crosses, another droplet it overlaps): the table's light assumes a whole, free sphere.
    Tested only for droplets whose sphere meets the bounding box of a shape that is not a
    droplet; overlapping droplets elsewhere are not looked for."""
    clear = np.ones(len(g.exit), bool)
    boxes = [(np.array(sh.bbox().min), np.array(sh.bbox().max)) for sh in scene.shapes()
             if not sh.id().startswith("droplet")]
    C = g.entry - g.radius[:, None] * g.normal_entry
    near = np.zeros(len(C), bool)
    for lo, hi in boxes:
        gap = np.maximum(np.maximum(lo - C, C - hi), 0)
        near |= np.sum(gap * gap, 1) <= g.radius ** 2
    idx = np.flatnonzero(near & (g.order >= 1))
    if len(idx) == 0:
        return clear
    nn, ne, p = g.normal_entry[idx], g.normal_exit[idx], g.order[idx]
    # the path's vertices on the sphere: p chords of equal central angle phi in the plane of
    # its entry and exit normals, turning whichever way ends at the exit
    phi = 2 * np.arcsin(np.clip(g.chord[idx] / p / 2, 0, 1))
    w = ne - np.sum(ne * nn, 1, keepdims=True) * nn
    wn = np.linalg.norm(w, axis=1, keepdims=True)
    alt = np.cross(nn, np.where(np.abs(nn[:, :1]) < 0.9, [1.0, 0, 0], [0, 1.0, 0]))
    w = np.where(wn > 1e-9, w / np.maximum(wn, 1e-12),
                 alt / np.maximum(np.linalg.norm(alt, axis=1, keepdims=True), 1e-12))

    def vertex(k, sign):
        a = (k * phi)[:, None]
        return np.cos(a) * nn + sign[:, None] * np.sin(a) * w
    sign = np.where(np.linalg.norm(vertex(p, np.ones(len(p))) - ne, axis=1) <=
                    np.linalg.norm(vertex(p, -np.ones(len(p))) - ne, axis=1), 1.0, -1.0)
    # chord ends drawn in to within the rendered droplet (a convex icosphere's facets lie
    # within its offset of the sphere), so a chord meets only what is inside the droplet
    shrink = (1 - 2 * g.offset[idx] / g.radius[idx])[:, None]
    Ci, Ri = C[idx], g.radius[idx][:, None]
    hit = np.zeros(len(idx), bool)
    for k in range(int(p.max())):
        on = k < p
        a = Ci + Ri * shrink * vertex(k, sign)
        b = Ci + Ri * shrink * vertex(k + 1, sign)
        d = b - a
        ln = np.linalg.norm(d, axis=1)
        ok = on & (ln > 0)
        if not ok.any():
            continue
        ray = mi.Ray3f(columns(mi.Point3f, a[ok]), columns(mi.Vector3f, d[ok] / ln[ok, None]))
        ray.maxt = flat(mi.Float, ln[ok])
        hit[np.flatnonzero(ok)] |= np.array(scene.ray_test(ray))
    clear[idx] = ~hit
    return clear


def splat(g: Glints, keep: np.ndarray, resolution) -> np.ndarray:
    """The glints' radiance in their pixels: (H, W, 3) float32."""
    w, h = resolution
    img = np.zeros((h, w, 3), np.float64)
    px = g.pixel[keep]
    np.add.at(img, (px[:, 1], px[:, 0]), g.radiance[keep])
    return img.astype(np.float32)


KAPPAS = 48                 # the far field's near-field axis: kappa = r / distance, squared-spaced
KAPPA_AXIS = (np.arange(KAPPAS) / (KAPPAS - 1)) ** 2
TRUST = 0.1                 # where the one-dimensional near field is this far off, the disc's
RADIUS_NODES = 32           # the far field's summed table: radius nodes (absorption's exp(-chi r L)
CHORD_SAMPLES = 8           # points across the disc per exit-location bin, for the disc's


def near_field(intensity: np.ndarray, kappas: np.ndarray) -> np.ndarray:
    """(P + 1, 2, KAPPAS, BINS): each order's intensity toward a point that sees the droplet
    at scattering angle theta from 1/kappa radii, summed over where on the disc it leaves.

    One-dimensional: each exit location's offset x along e_theta moves the angle it is seen
    at by -kappa x. The offset y across e_theta moves it too, at second order except near the
    forward and backward directions, where a peaked phase function (a droplet of ior near 1
    seen against the sun) averages very differently over the disc: read in one dimension,
    hard-cases:ior-low was 24 % too bright. Where the two differ by more than TRUST (summed
    over the orders, over a few bins), the disc's is used: exit points spread evenly across
    its chord at x, a point's angle near the nearer pole its polar distance
    sqrt(rho_x^2 + (kappa y)^2)."""
    theta = (np.arange(BINS) + 0.5) / BINS * math.pi
    fwd = theta < math.pi / 2
    y = (np.arange(CHORD_SAMPLES) + 0.5) / CHORD_SAMPLES * 2 - 1
    kap = np.asarray(kappas, np.float64)[:, None]                  # (KAPPAS, 1) against theta
    one_d = two_d = 0.0
    for j in range(SPREAD):
        x = X_SPREAD[j]
        row = intensity[:, :, j]
        one_d = one_d + _interp(row, theta - kap * x)
        rho = np.where(fwd, theta - kap * x, math.pi - theta + kap * x)
        seen = np.sqrt(rho[:, None] ** 2 + (kap[:, None] * math.sqrt(max(1 - x * x, 0.0)) *
                                            y[:, None]) ** 2)
        two_d = two_d + _interp(row, np.where(fwd, seen, math.pi - seen)).mean(-2)
    from scipy.ndimage import uniform_filter1d
    a, b = one_d.sum(axis=(0, 1)), two_d.sum(axis=(0, 1))
    diff = uniform_filter1d(np.abs(b - a), SMOOTH_BINS, axis=-1, mode="nearest")
    ref = uniform_filter1d(b, SMOOTH_BINS, axis=-1, mode="nearest")
    off = diff > TRUST * np.maximum(ref, 1e-6 * max(float(a.max()), 1e-30))
    return np.where(off, two_d, one_d)


class FarField:
    """The sun through every droplet a path enters from outside after its first vertex (a glint
    seen reflected in or through another droplet), for the integrator.

    A path from vertex o that enters droplet C gets, instead of the radiance at the point it
    happened to hit, the radiance averaged over C's disc as o sees it: the orders' light that
    reaches o (their intensity toward o, each read at theta - kappa x, kappa = r / |o - C|, as
    the camera's glints are: the near field of a droplet seen from close by), over r^2 pi. That
    is the same in expectation wherever the vertex's BSDF is smooth over C's solid angle, or a
    pixel's paths sweep C's disc (a sub-pixel image of C). Found by chance instead, these paths
    are the rare, huge samples that kept the mean GT at 0.97
    (docs/measurements/sun-nee-reference.md).
    Tables (numpy, here): per order and branch, intensity against (kappa, theta), and chords."""

    def __init__(self, mi, table: Table, scene, lookups, offset_frac: np.ndarray, mi_scenes):
        """mi_scenes: the scenes paths are traced in (the rendered one, and the ablations'
        bounce scene), in the order the integrator names them (`which`)."""
        import drjit as dr
        self.mi, self.dr = mi, dr
        fault = os.environ.get(FAULT, "")
        near = (table.near if fault != "nearfield"        # every droplet as if from afar
                else near_field(table.intensity, 0 * KAPPA_AXIS))
        if fault == "order1":
            near = near.copy()                  # not the table's own
            near[1] = 0
        chi = np.asarray(scene.material.absorption, np.float64)
        R = scene.droplets.radii.astype(np.float64)
        near = near.reshape(-1, KAPPAS, BINS)                 # (entries, KAPPAS, BINS)
        # the orders summed with each one's absorption exp(-chi r L), at radius nodes spanning
        # the scene's droplets (log-spaced, read linearly): one table read instead of one per
        # order and branch (26 reads of two tables: a quarter of a GT frame's time)
        if chi.max() > 0 and R.max() > R.min() * (1 + 1e-6):
            self.r_nodes = np.geomspace(R.min(), R.max(), RADIUS_NODES)
        else:
            self.r_nodes = np.array([R.max()])
        chans = 3 if chi.max() > 0 else 1
        att = np.exp(-chi[:chans, None, None, None] * self.r_nodes[None, :, None, None]
                     * table.chord.reshape(1, 1, -1, BINS))      # (chans, nodes, entries, BINS)
        summed = np.einsum("ekj,cqej->cqkj", near, att)
        self.chans = chans
        self.sum = flat(mi.Float, summed)
        u = np.asarray(scene.sun.direction, np.float64)
        u /= np.linalg.norm(u)
        self.u = mi.Vector3f(*map(float, u))
        self.E = mi.Color3f(*(float(e) / math.pi for e in scene.sun.irradiance))
        # in memory, not literals: a frame's kernel is then the same for every sun (and the
        # first frame's the same as the next; literals here made the second frame compile again)
        dr.make_opaque(self.u, self.E)
        # the droplet a hit is on: shape id -> first ordinal, then the mesh's level groups
        ids, order, groups = lookups
        self.start, self.groups = flat(mi.UInt32, ids, np.uint32), groups
        C = scene.droplets.centers.astype(np.float64)[order]
        R = scene.droplets.radii.astype(np.float64)[order]
        lift = R * (1 + offset_frac[order])
        self.C = columns(mi.Point3f, C)
        self.R = flat(mi.Float, R)
        pole = columns(mi.Point3f, C - u * lift[:, None])
        # each droplet's pole toward the sun, traced once per scene: the same rays a path's
        # vertex would trace (a per-vertex ray cast was most of this estimator's time)
        self.shadows = fault != "visibility"
        self.lit = [~sc.ray_test(mi.Ray3f(pole, -self.u)) for sc in mi_scenes]
        dr.eval(self.lit)

    def ordinal(self, si, active):
        """The droplet ordinal of a droplet hit: its shape's first, plus, in the merged mesh,
        the face's droplet within its level group."""
        dr, mi = self.dr, self.mi
        first = dr.gather(mi.UInt32, self.start, dr.reinterpret_array(mi.UInt32, si.shape),
                          active)
        prim = mi.UInt32(si.prim_index)
        off = mi.UInt32(0)
        for face0, faces, group_first in self.groups:      # at most 7 icosphere levels
            off = dr.select(prim >= face0, group_first + (prim - face0) // faces, off)
        return first + off

    def radiance(self, which, si, o, active):
        """Radiance toward o, averaged over the disc of the droplet `si` entered from o, in the
        scene mi_scenes[which]."""
        dr, mi = self.dr, self.mi
        i = self.ordinal(si, active)
        c = dr.gather(mi.Point3f, self.C, i, active)
        r = dr.gather(mi.Float, self.R, i, active)
        v = o - c
        dist = dr.norm(v)
        x = dr.acos(dr.clip(dr.dot(self.u, v) / dist, -1, 1)) / dr.pi * BINS - 0.5
        i0 = mi.UInt32(dr.clip(dr.floor(x), 0, BINS - 1))
        i1 = dr.minimum(i0 + 1, BINS - 1)
        t = dr.clip(x - mi.Float(i0), 0, 1)
        y = dr.sqrt(dr.clip(r / dist, 0, 1)) * (KAPPAS - 1)
        k0 = mi.UInt32(dr.clip(dr.floor(y), 0, KAPPAS - 2))
        s = dr.clip(y - mi.Float(k0), 0, 1)
        nodes = len(self.r_nodes)
        q0, w = mi.UInt32(0), mi.Float(0)
        if nodes > 1:
            z = (dr.log(r / float(self.r_nodes[0]))
                 / float(math.log(self.r_nodes[-1] / self.r_nodes[0])) * (nodes - 1))
            q0 = mi.UInt32(dr.clip(dr.floor(z), 0, nodes - 2))
            w = dr.clip(z - mi.Float(q0), 0, 1)
        q1 = dr.minimum(q0 + 1, nodes - 1)
        out = []
        for c in range(self.chans):
            def at(q, k, j):
                return dr.gather(mi.Float, self.sum, ((c * nodes + q) * KAPPAS + k) * BINS + j,
                                 active)

            def plane(q):
                return ((at(q, k0, i0) * (1 - t) + at(q, k0, i1) * t) * (1 - s)
                        + (at(q, k0 + 1, i0) * (1 - t) + at(q, k0 + 1, i1) * t) * s)
            out.append(plane(q0) * (1 - w) + plane(q1) * w)
        L = mi.Color3f(*out) if self.chans == 3 else mi.Color3f(out[0])
        if self.shadows:
            L = dr.select(dr.gather(mi.Bool, self.lit[which], i, active), L, 0)
        return dr.select(active, self.E * L, 0)


def droplet_lookups(mi_scenes, scene, levels) -> tuple:
    """(shape id -> first droplet ordinal, droplet index per ordinal, mesh level groups
    (first face, faces per droplet, first ordinal)) for the droplet shapes of `mi_scenes`:
    'droplet_i' spheres (ordinal i) or the merged 'droplets' mesh, whose droplets are laid
    out level by level (geometry.droplet_mesh); `levels` None for spheres."""
    import drjit as dr
    import mitsuba as mi
    ids = {}
    for s in mi_scenes:
        for sh, k in zip(s.shapes(), np.array(dr.reinterpret_array(mi.UInt32, s.shapes_dr()))):
            name = sh.id()
            if name == "droplets":
                ids[int(k)] = 0
            elif name.startswith("droplet_"):
                ids[int(k)] = int(name[len("droplet_"):])
    table = np.zeros(max(ids, default=0) + 1, np.uint32)
    for k, v in ids.items():
        table[k] = v
    if levels is None:
        return table, np.arange(scene.count), [(0, 1 << 30, 0)]
    from .geometry import icosphere, level_groups
    order, groups, face0 = [], [], 0
    for lv, idx in level_groups(levels):
        faces = len(icosphere(lv)[1])
        groups.append((face0, faces, sum(map(len, order))))
        order.append(idx)
        face0 += faces * len(idx)
    return table, np.concatenate(order), groups
