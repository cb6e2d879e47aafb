"""The sun's light from a droplet as a sphere scatters it (sun_model=physical): float64 rays
traced through a rough unit sphere, per Debye order p (the number of chords inside), with
Fresnel per polarisation at each microfacet (GGX, visible normals, the scene's roughness) and
the paper's Lambert term when the material has one (as the GT's blend of a dielectric and a
white diffuse). Reflected and transmitted rays both go on at every interface (no Fresnel
choice noise); origins and microfacet samples come from a scrambled Sobol sequence. The
trace is of a point sun and keeps sums (power, chord length, exit point), so the sun's disc
(a convolution over the angle), absorption and the droplet's radius are applied afterwards
(`table`): one trace per material, kept on disk (~/.cache/dropbench/gl-sun-tables), serves
every sun and scene.

What it gives the GL shaders (shaders/sun_table.glsl), against the angle between the view
direction and the sun's (720 bins over 0..180 degrees):
- `total`: each radius bin's average radiance over the droplet's projected disc (the
  intensity over pi r^2), per unit irradiance: the shading level of detail's table;
- `orders`: the same per entry (ENTRIES: p = 0, 1, each branch of p = 2 and 3 about its
  rainbow, p >= 4 together), and `exit`: where that light leaves the sphere, its mean offset
  from the centre toward the light's travel across the view (in radii) and its spread, so a
  resolved droplet shows each order as a splat at its exit point."""
from __future__ import annotations

import hashlib
import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

ENTRIES = 7                  # p0, p1, p2 inner/outer branch, p3 inner/outer branch, p >= 4
ORDERS = 8                   # chords traced; what is still inside after them is dropped
RAYS = 1 << 18               # 1.6 s here; texel noise 0.7 % median, 2.9 % p95 (vs 2^22)
CHUNK = 1 << 17
FAULT = "DROPBENCH_GL_SUN_FAULT"    # a planted fault for tests: "order1" drops p = 1


@dataclass(frozen=True)
class PhaseTable:
    angles: int
    total: np.ndarray        # (bins, angles, 3) average radiance per unit irradiance
    orders: np.ndarray       # (bins, ENTRIES, angles, 3) the same per entry
    exit: np.ndarray         # (ENTRIES, angles, 2) mean offset toward the sun, spread (radii)


def _basis(n):
    """Tangent frames (t, b) of unit normals n (Duff et al. 2017)."""
    sign = np.where(n[:, 2] >= 0, 1.0, -1.0)
    a = -1.0 / (sign + n[:, 2])
    bb = n[:, 0] * n[:, 1] * a
    t = np.stack([1 + sign * n[:, 0] ** 2 * a, sign * bb, -sign * n[:, 0]], 1)
    b = np.stack([bb, sign + n[:, 1] ** 2 * a, -n[:, 1]], 1)
    return t, b


def _dot(a, b):
    return np.einsum("ij,ij->i", a, b)


def _ggx_visible(n, w, alpha, u1, u2):
    """Microfacet normals of GGX (alpha) about n, sampled in proportion to their visible area
    from w (unit, on n's side; Heitz 2018)."""
    t, b = _basis(n)
    v = np.stack([_dot(w, t), _dot(w, b), _dot(w, n)], 1)
    vh = v * np.array([alpha, alpha, 1.0])
    vh /= np.linalg.norm(vh, axis=1, keepdims=True)
    lens = vh[:, 0] ** 2 + vh[:, 1] ** 2
    inv = np.where(lens > 0, 1 / np.sqrt(np.maximum(lens, 1e-300)), 0.0)
    t1 = np.stack([-vh[:, 1] * inv, vh[:, 0] * inv, np.zeros_like(inv)], 1)
    t1[lens <= 0] = (1.0, 0.0, 0.0)
    t2 = np.cross(vh, t1)
    r, phi = np.sqrt(u1), 2 * math.pi * u2
    p1, p2 = r * np.cos(phi), r * np.sin(phi)
    s = 0.5 * (1 + vh[:, 2])
    p2 = (1 - s) * np.sqrt(np.maximum(1 - p1 * p1, 0)) + s * p2
    nh = (p1[:, None] * t1 + p2[:, None] * t2 +
          np.sqrt(np.maximum(1 - p1 * p1 - p2 * p2, 0))[:, None] * vh)
    m = np.stack([alpha * nh[:, 0], alpha * nh[:, 1], np.maximum(nh[:, 2], 1e-12)], 1)
    m /= np.linalg.norm(m, axis=1, keepdims=True)
    return m[:, :1] * t + m[:, 1:2] * b + m[:, 2:] * n


def _g1(cos_n, alpha):
    """Smith's masking of GGX for a direction at cos_n to the macro normal."""
    c = np.clip(cos_n, 1e-12, 1.0)
    tan2 = (1 - c * c) / (c * c)
    return np.where(cos_n > 0, 2 / (1 + np.sqrt(1 + alpha * alpha * tan2)), 0.0)


def _fresnel(cos_i, eta):
    """R_s, R_p and the refracted cosine for light at cos_i meeting a medium eta times denser
    (1 and 1 under total internal reflection)."""
    sin2_t = (1 - cos_i * cos_i) / (eta * eta)
    tir = sin2_t >= 1
    cos_t = np.sqrt(np.maximum(1 - sin2_t, 0))
    rs = ((cos_i - eta * cos_t) / (cos_i + eta * cos_t)) ** 2
    rp = ((eta * cos_i - cos_t) / (eta * cos_i + cos_t)) ** 2
    return np.where(tir, 1.0, rs), np.where(tir, 1.0, rp), cos_t, tir


def _interface(d, n, eta, alpha, u1, u2):
    """A ray travelling d meets a surface of macro normal n (facing d's side) into a medium
    eta times denser: (reflected dir, its (s, p) weights, refracted dir, its weights)."""
    m = _ggx_visible(n, -d, alpha, u1, u2)
    ci = -_dot(d, m)
    m = np.where(ci[:, None] < 0, -m, m)
    ci = np.abs(ci)
    rs, rp, ct, tir = _fresnel(ci, eta)
    r = d + 2 * ci[:, None] * m
    t = d / eta + (ci / eta - ct)[:, None] * m
    t /= np.linalg.norm(t, axis=1, keepdims=True)
    gr, gt = _g1(_dot(r, n), alpha), _g1(-_dot(t, n), alpha) * ~tir
    return r, np.stack([rs * gr, rp * gr], 1), t, np.stack([(1 - rs) * gt, (1 - rp) * gt], 1)


class _Bins:
    """Power per (entry, texel: a bin of the angle between view and sun), and the moments of
    its chord length inside and of where it leaves (so absorption and radius are applied
    later, without tracing again)."""

    def __init__(self, angles):
        self.n = angles
        self.mom = np.zeros((5, ENTRIES, angles))   # sum w, w l, w l^2, w u, w (u^2 + v^2)/2

    def add(self, entry, w, length, x, s):
        """w: (k,) power; length: chord length inside (unit sphere); x: exit points; s: exit
        directions (the light travelled along +z before)."""
        if not len(w):
            return
        view_sun = np.arccos(np.clip(-s[:, 2], -1, 1))           # view vs sun: pi - theta
        j = np.minimum((view_sun / math.pi * self.n).astype(int), self.n - 1)
        perp = x - _dot(x, s)[:, None] * s
        e1 = -s[:, 2:3] * s
        e1[:, 2] += 1.0                                             # +z across the view
        e1 /= np.maximum(np.linalg.norm(e1, axis=1, keepdims=True), 1e-12)
        u = _dot(perp, e1)
        v2 = np.maximum(_dot(perp, perp) - u * u, 0)
        e = np.full(len(w), entry) if np.isscalar(entry) else entry
        size, idx = ENTRIES * self.n, e * self.n + j
        for q, val in enumerate((w, w * length, w * length ** 2, w * u,
                                 w * 0.5 * (u * u + v2))):
            self.mom[q] += np.bincount(idx, val, size).reshape(ENTRIES, self.n)


def _solid_angles(angles: int) -> np.ndarray:
    """Each bin's solid angle (bins of the angle between view and sun over 0..pi)."""
    edges = np.arange(angles + 1) * (math.pi / angles)
    return 2 * math.pi * (np.cos(edges[:-1]) - np.cos(edges[1:]))


def _entry_of(p, b, ior):
    """The entry of order p for rays of impact parameter b (branches about the rainbow)."""
    if p <= 1:
        return np.full(len(b), p)
    if p >= 4:
        return np.full(len(b), 6)
    bow = math.sqrt(max(1 - (ior * ior - 1) / (p * p - 1), 0))
    return np.where(b < bow, 2 * p - 2, 2 * p - 1)


def _trace_chunk(bins, q, rays, ior, alpha, diffuse, drop):
    """One chunk of rays from a point sun along +z; q: (k, dims) Sobol points (dimension 0:
    the impact parameter, 3-4 the entry's microfacet, 5-6 the Lambert direction, 5 + 2p and
    6 + 2p the exit of order p; 1-2 are unused, the disc's before it became a convolution)."""
    k = len(q)
    b = np.sqrt(q[:, 0])
    x = np.stack([b, np.zeros(k), -np.sqrt(1 - b * b)], 1)
    d = np.tile([0.0, 0.0, 1.0], (k, 1))
    keep = 1 - diffuse
    r, wr, t, wt = _interface(d, x, ior, alpha, q[:, 3], q[:, 4])
    w0 = np.full(k, math.pi / rays)                          # unit irradiance on pi
    bins.add(0, keep * w0 * wr.mean(1), np.zeros(k), x, r)
    if diffuse > 0:                                                 # white Lambert, outside
        cu, phi = np.sqrt(q[:, 5]), 2 * math.pi * q[:, 6]
        tt, bb = _basis(x)
        sq = np.sqrt(1 - cu * cu)
        s = (sq * np.cos(phi))[:, None] * tt + (sq * np.sin(phi))[:, None] * bb + cu[:, None] * x
        bins.add(0, diffuse * w0, np.zeros(k), x, s)
    w = keep * w0[:, None] * wt              # per polarisation: the power is their mean
    d, length = t, np.zeros(k)
    for p in range(1, ORDERS + 1):
        chord = np.maximum(-2 * _dot(x, d), 0)
        x = x + chord[:, None] * d
        x /= np.linalg.norm(x, axis=1, keepdims=True)
        length = length + chord
        u1, u2 = q[:, 5 + 2 * p], q[:, 6 + 2 * p]
        r, wr, t, wt = _interface(d, -x, 1 / ior, alpha, u1, u2)
        out = 0.5 * (w * wt).sum(1) * keep
        if p != drop:
            bins.add(_entry_of(p, b, ior), out, length, x, t)
        w = w * wr * keep
        d = r
        # rays whose power inside is spent go no further (what they drop is below 1e-6 each)
        live = w.sum(1) > 1e-6 * w0
        if not live.all():
            w, d, x, length, b, q, w0 = (a[live] for a in (w, d, x, length, b, q, w0))


@dataclass(frozen=True)
class Trace:
    """What the rays from a point sun gave: per (entry, texel) the sums of power w, w l,
    w l^2 (l the chord length inside, unit sphere), w u and w (u^2 + v^2) / 2 (u, v where it
    leaves, toward the light's travel and across, in radii). Sums, so the sun's disc is a
    convolution of them over the angle (`table`)."""
    angles: int
    mom: np.ndarray          # (5, ENTRIES, angles)


def measure(ior, alpha, diffuse=0.0, angles=720, rays=None, seed=7, fault="") -> Trace:
    from scipy.stats import qmc
    rays = rays or RAYS
    bins = _Bins(angles)
    eng = qmc.Sobol(7 + 2 * ORDERS, scramble=True, seed=seed)
    drop = 1 if fault == "order1" else -1
    for _ in range(max(rays // CHUNK, 1)):
        _trace_chunk(bins, eng.random(min(CHUNK, rays)), rays, ior, alpha, diffuse, drop)
    return Trace(angles, bins.mom)


def disc_kernel(sun_radius: float, angles: int) -> np.ndarray:
    """The sun's disc across the scattering angle (a half circle of its angular radius),
    integrated over each bin's width, as weights on bin offsets -m ... m."""
    width = math.pi / angles
    m = int(math.ceil(sun_radius / width + 0.5))
    x = (np.arange((2 * m + 1) * 64) + 0.5) / 64 * width - (m + 0.5) * width
    prof = np.sqrt(np.maximum(sun_radius ** 2 - x * x, 0)) if sun_radius > 0 else \
        (np.abs(x) < 0.5 * width / 64).astype(float)
    ker = prof.reshape(2 * m + 1, 64).sum(1)
    return ker / ker.sum()


def _blur(mom: np.ndarray, ker: np.ndarray) -> np.ndarray:
    """Convolve along the last (angle) axis; the ends mirror (0 and 180 degrees are axes of
    the scattering's symmetry)."""
    m = len(ker) // 2
    if m == 0:
        return mom
    pad = np.concatenate([mom[..., m:0:-1], mom, mom[..., -2:-m - 2:-1]], -1)
    out = np.zeros_like(mom)
    for i, w in enumerate(ker):
        out += w * pad[..., i:i + mom.shape[-1]]
    return out


def table(trace: Trace, radii, chi, sun_radius: float) -> PhaseTable:
    """The trace under the sun's disc, absorbed in droplets of each radius (chi: 1/length per
    channel): each entry's exp(-chi r l) averaged over its chord lengths as a gamma
    distribution of their mean and variance (exact as the spread goes to 0; measured against
    the traced rays' own average at roughness 0.01 and 0.1, chi r 0.02-7: within 1.5 % per
    texel (99th percentile), 0.04 % in energy)."""
    w, wl, wl2, wu, wr2 = _blur(trace.mom, disc_kernel(sun_radius, trace.angles))
    safe = np.maximum(w, 1e-300)
    lm, um = wl / safe, wu / safe
    radiance = w / _solid_angles(trace.angles)[None] / math.pi                     # (E, A)
    exit_ = np.stack([um, np.sqrt(np.maximum(wr2 / safe - 0.5 * um * um, 0))], -1)
    k = np.outer(np.asarray(radii, float), np.asarray(chi, float))[:, None, None, :]
    mean = lm[None, ..., None]
    var = np.maximum(wl2 / safe - lm * lm, 0)[None, ..., None]
    scale = var / np.maximum(mean, 1e-300)                   # gamma: shape mean / scale
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        gamma = np.exp(-(mean / np.maximum(scale, 1e-300)) * np.log1p(k * scale))
    att = np.where(scale > 1e-12, gamma, np.exp(-k * mean))
    orders = radiance[None, ..., None] * att                               # (bins, E, A, 3)
    return PhaseTable(trace.angles, orders.sum(1), orders, exit_)


def _load_trace(f) -> Trace:
    with np.load(f) as z:
        return Trace(int(z["angles"]), z["mom"])


def cached(ior, alpha, sun_radius, radii, chi, diffuse=0.0, angles=720) -> PhaseTable:
    """table() of measure(), the trace kept on disk (DROPBENCH_TABLE_CACHE/gl, default
    ~/.cache/dropbench/gl-sun-tables) under a key of its arguments and this file's source:
    one trace per material serves every sun, radius and absorption, made by one process while
    the others that need it wait."""
    from scenes import atomic
    fault = os.environ.get(FAULT, "")
    args = (float(ior), float(alpha), float(diffuse), int(angles), RAYS, fault)
    key = hashlib.sha256(repr((args, hashlib.sha256(Path(__file__).read_bytes()).hexdigest()))
                         .encode()).hexdigest()[:24]
    base = os.environ.get("DROPBENCH_TABLE_CACHE")
    root = (Path(base) / "gl" if base else
            Path.home() / ".cache" / "dropbench" / "gl-sun-tables")
    t = atomic.made_once(
        root / f"{key}.npz", _load_trace,
        lambda: measure(ior, alpha, diffuse, angles, fault=fault),
        lambda f, t: atomic.write(f, lambda fh: np.savez(fh, angles=t.angles, mom=t.mom)))
    return table(t, radii, chi, sun_radius)
