"""local_env = trace and sun_shadow = occluders (shaders/occluder_trace.glsl) on the GL device:
the BVH holds every occluder triangle; a droplet in front of a checkered wall, with a box its
reflections meet, refracts and reflects exactly what a float64 ray caster finds there; a
droplet behind an occluder gets no sun, one beside it all of it."""
import dataclasses as dc

import numpy as np
import pytest

from backends.gl.occluder_trace import TEX, build_bvh, triangles
from backends.gl_impostor import GLImpostorBackend
from backends.gl_tess import GLTessBackend
from scenes import Camera, Droplets, Environment, Sun
from scenes.model import Box, Checker, Plane
from tests.gl_helpers import render, silhouette_distance_px, single
from tests.reference_model import Model, ray_sphere_front

BACKENDS = [GLTessBackend, GLImpostorBackend]


def _hits(o, d, tri):
    """float64 Moller-Trumbore: nearest triangle index (-1: none), its t and (u, v)."""
    v0, e1, e2 = tri[:, 0], tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]
    p = np.cross(d[:, None], e2[None])
    det = np.einsum("rfk,fk->rf", p, e1)
    ok = np.abs(det) > 1e-14
    inv = np.where(ok, 1 / np.where(ok, det, 1), 0)
    s = o[:, None] - v0[None]
    u = np.einsum("rfk,rfk->rf", s, p) * inv
    q = np.cross(s, e1[None])
    v = np.einsum("rk,rfk->rf", d, q) * inv
    t = np.einsum("fk,rfk->rf", e2, q) * inv
    t = np.where(ok & (u >= 0) & (v >= 0) & (u + v <= 1) & (t > 1e-9), t, np.inf)
    k = t.argmin(axis=1)
    r = np.arange(len(o))
    return np.where(np.isfinite(t[r, k]), k, -1), t[r, k], u[r, k], v[r, k]


class Traced(Model):
    """The float64 model with the occluders in front of the environment."""

    def __init__(self, scene, **kw):
        super().__init__(scene, **kw)
        self.tri, self.uv, self.occ = triangles(scene)
        self.tex = [o.texture.bake(TEX) for o in scene.occluders]
        self.L_sun = np.asarray(scene.sun.direction, np.float64)
        self.L_sun /= np.linalg.norm(self.L_sun)

    def seen(self, o, d):
        k, _, u, v = _hits(o, d, self.tri)
        out = self.env_rad(d)
        for i in np.flatnonzero(k >= 0):
            uv = (1 - u[i] - v[i]) * self.uv[k[i], 0] + u[i] * self.uv[k[i], 1] + \
                v[i] * self.uv[k[i], 2]
            x, y = np.clip(np.floor(uv * TEX).astype(int), 0, TEX - 1)
            out[i] = self.tex[self.occ[k[i]]][y, x]
        return out

    def sun_open(self, C):
        return (_hits(C, np.broadcast_to(-self.L_sun, C.shape), self.tri)[0] < 0) * 1.0


def test_the_bvh_holds_every_triangle_once_inside_its_boxes():
    sc = _wall_and_box()
    tri = triangles(sc)[0]
    nodes, order = build_bvh(tri)
    assert sorted(order) == list(range(len(tri)))
    seen = []
    for n in nodes:
        lo, hi, first, count = n[:3], n[4:7], int(n[3]), int(n[7])
        kids = (range(first, first + count) if count else ())
        for i in kids:
            assert (tri[order[i]] >= lo - 1e-12).all() and (tri[order[i]] <= hi + 1e-12).all()
            seen.append(order[i])
        if not count:                  # children inside their parent
            for c in (first, first + 1):
                assert (nodes[c][:3] >= lo).all() and (nodes[c][4:7] <= hi).all()
    assert sorted(seen) == list(range(len(tri)))


def _wall_and_box():
    """A clear droplet before a checkered wall (what it refracts) beside a box on the
    camera's side (what its left half reflects)."""
    cam = Camera(position=(0, 0, 3), target=(0, 0, 0), resolution=(160, 120), fov_y_deg=30)
    wall = Plane(center=(0, 0, -2), normal=(0, 0, 1), size=(12, 12),
                 texture=Checker(a=(0.9, 0.1, 0.05), b=(0.1, 0.7, 0.2), cells=(24, 24)))
    box = Box(center=(-1.6, 0.0, 2.0), size=(1.2, 2.0, 1.0),
              texture=Checker(a=(0.9, 0.9, 0.1), b=(0.2, 0.2, 0.9), cells=(4, 4)))
    sc = single((0.0, 0.0, 0.0), 0.4, cam=cam, ior=1.33, absorption=(0.05, 0.2, 0.4))
    return dc.replace(sc, occluders=(wall, box), environment=Environment(type="sky"))


@pytest.mark.gl
@pytest.mark.parametrize("backend", BACKENDS)
def test_a_droplet_sees_exactly_the_occluders_its_rays_meet(backend):
    sc = _wall_and_box()
    img = render(sc, backend=backend, local_env="trace", shade_lod_px=0,
                 sun_model="paper").image      # the float64 model is the paper's
    cam = sc.camera
    inside = silhouette_distance_px(sc) < -1.5          # whole pixels of the droplet
    py, px = np.nonzero(inside)
    d = cam.pixel_rays(px + 0.5, py + 0.5)
    eye = np.asarray(cam.position, np.float64)
    C, R = sc.droplets.centers.astype(np.float64), sc.droplets.radii.astype(np.float64)
    t = ray_sphere_front(eye, d, C, R)[:, 0]
    P = eye + t[:, None] * d
    m = len(P)
    want = Traced(sc, composite="opaque").shade(P, np.broadcast_to(C[0], (m, 3)),
                                                 np.full(m, R[0]), eye)[0]
    sky = Model(sc, composite="opaque").shade(P, np.broadcast_to(C[0], (m, 3)),
                                              np.full(m, R[0]), eye)[0]
    got = img[py, px, :3]
    # the local scene is most of the droplet's light here (the test would pass with the sky)
    assert np.abs(want - sky).max(axis=1).mean() > 0.1
    err = np.abs(got - want).max(axis=1)
    # a refracted ray that ends on a checker edge may read the next texel in float32: few do
    assert (err < 2e-3).mean() > 0.97, np.percentile(err, [50, 90, 99])
    assert np.median(err) < 2e-4


def _shadowed_and_open():
    """Two droplets under the sun: a box between the first and the sun, the second beside."""
    sun = Sun(direction=(0.35, -0.75, -0.55))
    L = np.asarray(sun.direction) / np.linalg.norm(sun.direction)
    box = Box(center=tuple(-1.0 * L), size=(0.5, 0.5, 0.5))
    cam = Camera(position=(0, 0, 3), target=(0.5, 0, 0), resolution=(160, 120), fov_y_deg=40)
    sc = single((0.0, 0.0, 0.0), 0.2, cam=cam)
    return dc.replace(sc, droplets=Droplets([(0.0, 0.0, 0.0), (1.0, -0.3, 0.0)], [0.2, 0.2]),
                      occluders=(box,), sun=sun)


@pytest.mark.gl
@pytest.mark.parametrize("backend, kw", [(GLTessBackend, {}), (GLImpostorBackend, {}),
                                         (GLImpostorBackend, {"impostor": "quad"})])
@pytest.mark.parametrize("lod", [0, 1000])
def test_a_droplet_behind_an_occluder_gets_no_sun(backend, kw, lod):
    """The shadow is traced once per droplet in the vertex stage, and passed on to the
    fragment stage through each pipeline's stages (tessellation, geometry, point sprite)."""
    sc = _shadowed_and_open()
    model = Traced(sc)
    assert model.sun_open(sc.droplets.centers.astype(np.float64)).tolist() == [0.0, 1.0]
    shadow = render(sc, backend=backend, sun_shadow="occluders", shade_lod_px=lod, **kw)
    lit = render(sc, backend=backend, shade_lod_px=lod, **kw)
    dark = render(dc.replace(sc, sun=dc.replace(sc.sun, irradiance=(0, 0, 0))),
                  backend=backend, shade_lod_px=lod, **kw)
    w = sc.camera.resolution[0]
    left, right = slice(0, w // 2), slice(w // 2, w)      # the droplets' halves of the frame
    assert "OCCLUDER_SHADOW" in shadow.extra["defines"]
    a, b = shadow.image[:, left], dark.image[:, left]
    assert np.abs(a - b).max() < 1e-5
    # the sun mattered there (per droplet, a glint averaged over the disc: 0.005)
    assert np.abs(lit.image[:, left] - b).max() > 2e-3
    assert np.abs(shadow.image[:, right] - lit.image[:, right]).max() < 1e-5
