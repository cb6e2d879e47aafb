"""Float64 reference of the droplet shading model, written independently of the GLSL:
the refracted-light entry points come from plain bisection on the unsquared relation, so the
shader's Newton solver is checked, not copied. Also a per-pixel CPU ray caster that
composites droplets front to back, for the depth-peeling test."""
from __future__ import annotations

import numpy as np

from harness.regress.numerics import ref_entry, ref_fresnel
from scenes import environment as envmod


def _unit(v):
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def _dot(a, b):
    return np.sum(a * b, axis=-1)


def fresnel(ci, eta):
    return ref_fresnel(ci, eta)


def entry_paths(n, psi):
    return ref_entry(n, psi)


def refract_in(d, n, eta):
    ci = np.clip(-_dot(d, n), 0, 1)[..., None]
    k = 1 / eta
    ct = np.sqrt(np.maximum(1 - k * k * (1 - ci * ci), 0))
    return _unit(k * d + (k * ci - ct) * n)


def refract_out(d, n, eta):
    ci = np.clip(_dot(d, n), 0, 1)[..., None]
    ct = np.sqrt(np.maximum(1 - eta * eta * (1 - ci * ci), 0))
    return _unit(eta * (d - ci * n) + ct * n)


def ggx_spec(m, l, o, a):
    ml, mo = _dot(m, l), _dot(m, o)
    h = _unit(l + o)
    nh = np.maximum(_dot(m, h), 0)
    a2 = a * a
    D = a2 / (np.pi * (nh * nh * (a2 - 1) + 1) ** 2)
    G1 = lambda x: 2 * x / (x + np.sqrt(a2 + (1 - a2) * x * x))   # noqa: E731
    val = D * G1(np.maximum(ml, 1e-30)) * G1(np.maximum(mo, 1e-30)) / (4 * np.maximum(mo, 1e-30))
    return np.where((ml > 0) & (mo > 0), val, 0.0)


class Model:
    """The paper's shading model (docs/design.md, shaders/droplet_shading.glsl) in float64."""

    def __init__(self, scene, composite="transmit", paths="all", env_orders=1):
        m, sun = scene.material, scene.sun
        self.eta, self.rough, self.kd = m.ior, m.roughness, m.diffuse_weight
        self.chi = np.asarray(m.absorption, np.float64)
        self.L = _unit(np.asarray(sun.direction, np.float64))
        self.E = np.asarray(sun.irradiance, np.float64)
        self.env = scene.environment
        self.cube = envmod.bake_cubemap(self.env) if self.env.type != "none" else None
        self.composite, self.paths, self.env_orders = composite, paths, env_orders

    def env_rad(self, d):
        if self.cube is None:
            return np.zeros(d.shape[:-1] + (3,))
        return envmod.sample_cubemap(self.cube, d.reshape(-1, 3)).reshape(d.shape[:-1] + (3,))

    def seen(self, o, d):
        """What a ray leaving a droplet at o along d sees: the environment (a subclass may
        put a local scene in front of it)."""
        return self.env_rad(d)

    def sun_open(self, C):
        """1 where the sun reaches the droplet at C (M,3), 0 in an occluder's shadow."""
        return np.ones(len(C))

    def lobe(self, m, l, o, kd, ks):
        val = ggx_spec(m, l, o, self.rough) * ks
        val = val + self.kd / np.pi * np.maximum(_dot(m, l), 0) * kd
        return val[..., None] * self.E

    def inside(self, nx, R):
        """Per real path: inside direction F (M,3), T, Rf, length (M,), valid mask."""
        L = self.L
        cpsi = np.clip(_dot(nx, L), -1, 1)
        perp = nx - cpsi[:, None] * L
        sp = np.linalg.norm(perp, axis=1)
        psi = np.arctan2(sp, cpsi)
        fallback = _unit(np.cross(L, [0, 1, 0] if abs(L[1]) < 0.9 else [1, 0, 0]))
        e2 = np.where(sp[:, None] > 1e-12, perp / np.maximum(sp, 1e-300)[:, None], fallback)
        a, side, cnt = entry_paths(self.eta, psi)
        out = []
        kmax = 1 if self.paths == "first" else 3
        for i in range(kmax):
            ok = i < cnt
            ai = np.where(ok, a[:, i], 0.0)
            si = np.where(ok, side[:, i], 1.0)
            ni = -np.cos(ai)[:, None] * L + (si * np.sin(ai))[:, None] * e2
            F = refract_in(np.broadcast_to(L, ni.shape), ni, self.eta)
            T, Rf = fresnel(np.cos(ai), self.eta)
            ln = 2 * R * np.sqrt(1 - (np.sin(ai) / self.eta) ** 2)
            out.append((F, T, Rf, ln, ok))
        return out

    def shade(self, P, C, R, eye):
        """P (M,3) front points on the sphere (C (M,3), R (M,)); returns colour, transmit."""
        v = _unit(P - eye)
        nf = _unit(P - C)
        eta = self.eta
        Tv, Rv = fresnel(-_dot(v, nf), eta)
        col = Rv[:, None] * self.seen(P, v - 2 * _dot(v, nf)[:, None] * nf)
        t = refract_in(v, nf, eta)
        pc = P - C
        b = _dot(pc, t)
        chord = np.maximum(-b + np.sqrt(np.maximum(b * b - (_dot(pc, pc) - R * R), 0)), 0)
        B = P + chord[:, None] * t
        nb = _unit(B - C)
        a_view = np.exp(-self.chi * chord[:, None])
        L = np.broadcast_to(self.L, P.shape)
        mirror = lambda D, m: 2 * _dot(D, m)[:, None] * m - D     # noqa: E731

        direct_f = _dot(L, nf) < 0
        Tf, _ = fresnel(-_dot(L, nf), eta)
        front = np.where(direct_f[:, None], self.lobe(nf, -L, -v, 1.0, 1 - Tf), 0.0)
        for F, T, Rf, ln, ok in self.inside(nf, R):
            D = refract_out(F, nf, eta)
            c = np.exp(-self.chi * ln[:, None]) * self.lobe(nf, mirror(D, nf), -v, T, T * T)
            front += np.where((~direct_f & ok)[:, None], c, 0.0)

        direct_b = _dot(L, nb) < 0
        Tb, _ = fresnel(-_dot(L, nb), eta)
        Fb = refract_in(L, nb, eta)
        back = np.where(direct_b[:, None], self.lobe(-nb, mirror(Fb, -nb), -t, 1.0, Tb), 0.0)
        for F, T, Rf, ln, ok in self.inside(nb, R):
            c = np.exp(-self.chi * ln[:, None]) * self.lobe(-nb, -F, -t, T, T * Rf)
            back += np.where((~direct_b & ok)[:, None], c, 0.0)
        col = col + self.sun_open(C)[:, None] * (front + Tv[:, None] * a_view * back)
        trans = (Tv * Tv)[:, None] * a_view
        # orders p >= 2 of the environment: reflected inside at each exit point in turn, the
        # next point found by intersecting the sphere again (not by the equal-chord shortcut)
        d, Q, n, w = t, B, nb, trans
        for _ in range(2, self.env_orders + 1):
            d = d - 2 * _dot(d, n)[:, None] * n
            b2 = _dot(Q - C, d)
            ln = np.maximum(-b2 + np.sqrt(np.maximum(b2 * b2 - (_dot(Q - C, Q - C) - R * R),
                                                     0)), 0)
            Q = Q + ln[:, None] * d
            n = _unit(Q - C)
            w = w * Rv[:, None] * np.exp(-self.chi * ln[:, None])
            col = col + w * self.seen(Q, refract_out(d, n, eta))
        if self.composite == "opaque":
            col = col + trans * self.seen(B, refract_out(t, nb, eta))
            trans = np.zeros_like(trans)
        return col, trans


def disc_average(model, V, R, rings=200, sectors=256):
    """The model's (colour, transmittance) averaged over the projected disc of a droplet of
    radius R seen along the unit direction V by parallel rays: Gauss-Legendre in
    mu = cos(incidence) (area element mu dmu, so the Fresnel rim is resolved) x a uniform
    rule in angle."""
    V = _unit(np.asarray(V, np.float64))
    e1 = _unit(np.cross([0, 1, 0] if abs(V[1]) < 0.9 else [1, 0, 0], V))
    e2 = np.cross(V, e1)
    x, w = np.polynomial.legendre.leggauss(rings)
    mu = 0.5 * (x + 1)
    phi = 2 * np.pi * (np.arange(sectors) + 0.5) / sectors
    MU, PH = (a.ravel() for a in np.meshgrid(mu, phi, indexing="ij"))
    wt = np.repeat(w * mu, sectors) / sectors          # sums to 1: 2 mu dmu over (0, 1)
    rho = np.sqrt(1 - MU * MU)
    n = (rho * np.cos(PH))[:, None] * e1 + (rho * np.sin(PH))[:, None] * e2 - MU[:, None] * V
    P = R * n
    col, tr = model.shade(P, np.zeros_like(P), np.full(len(P), float(R)), P - V)
    return wt @ col, wt @ tr


def ray_sphere_front(o, d, C, R):
    """Nearest front hit distance of rays (o, d (M,3)) with spheres C (K,3), R (K,): (M,K)."""
    oc = o[None, :] - C if o.ndim == 1 else o[:, None, :] - C[None]
    oc = np.broadcast_to(oc, (d.shape[0], C.shape[0], 3))
    b = np.einsum("mkj,mj->mk", oc, d)
    c = np.einsum("mkj,mkj->mk", oc, oc) - R[None] ** 2
    disc = b * b - c
    t = np.where(disc >= 0, -b - np.sqrt(np.maximum(disc, 0)), np.inf)
    return np.where(t > 0, t, np.inf)


def render_pixels(scene, px, py, layers=8, composite="transmit", paths="all", env_orders=1):
    """Reference colour of the given pixel centres: droplets hit along each ray, nearest first,
    composited front to back over the environment (scenes without occluders)."""
    assert not scene.occluders, "reference caster handles droplets over the environment only"
    model = Model(scene, composite, paths, env_orders)
    cam = scene.camera
    eye = np.asarray(cam.position, np.float64)
    d = cam.pixel_rays(px, py)
    C = scene.droplets.centers.astype(np.float64)
    R = scene.droplets.radii.astype(np.float64)
    t = ray_sphere_front(eye, d, C, R)
    order = np.argsort(t, axis=1)[:, :layers]
    acc = np.zeros((len(d), 3))
    tau = np.ones((len(d), 3))
    for k in range(order.shape[1]):
        idx = order[:, k]
        tk = t[np.arange(len(d)), idx]
        hit = np.isfinite(tk)
        if not hit.any():
            break
        P = eye + np.where(hit, tk, 1.0)[:, None] * d
        col, tr = model.shade(P, C[idx], R[idx], eye)
        acc += np.where(hit[:, None], tau * col, 0)
        tau = np.where(hit[:, None], tau * tr, tau)
    return acc + tau * model.env_rad(d)
