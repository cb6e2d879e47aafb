"""Helpers for GL tests: render a scene in-process, the float64 LOD formula, scene builders."""
import math

import numpy as np

from backends.gl_tess import GLTessBackend
from scenes import Camera, Droplets, Environment, Material, Scene, Sun


def render(scene, backend=GLTessBackend, **settings):
    b = backend()
    s = b.settings({"warmup": 0, "frames": 1, **settings})
    b.prepare(scene, s)
    try:
        return b.render()
    finally:
        b.close()


def lod_levels(scene, lod_px=0.5, max_level=64):
    """The level of detail of shaders/lod.glsl in float64: level per droplet, 0 = culled,
    plus a mask of droplets whose level sits within rounding of a step."""
    cam = scene.camera
    v = cam.view_matrix()
    c = scene.droplets.centers.astype(np.float64) @ v[:3, :3].T + v[:3, 3]
    R = scene.droplets.radii.astype(np.float64)
    z = -c[:, 2]
    ty = math.tan(math.radians(cam.fov_y_deg) / 2)
    tx = ty * cam.aspect
    out = (z + R < cam.near) | (z - R > cam.far)
    for sgn in (1, -1):
        out |= (sgn * c[:, 0] - tx * z) / math.sqrt(1 + tx * tx) > R
        out |= (sgn * c[:, 1] - ty * z) / math.sqrt(1 + ty * ty) > R
    p = cam.projection_matrix()
    w, h = cam.resolution
    scale = 0.5 * max(p[0, 0] * w, p[1, 1] * h)
    d_eff = np.where(z > 0, z * z / np.linalg.norm(c, axis=1), 0.0)
    x = lod_px * d_eff / (R * scale)
    a0 = 4 * np.arcsin(np.minimum(1.0, np.sqrt(0.5 * x)))
    with np.errstate(divide="ignore"):
        raw = 1 / np.tan(0.5 * a0)
    L = np.where(a0 >= np.pi / 2, 1, np.where(a0 <= 0, max_level, np.ceil(raw - 1e-4)))
    L = np.clip(L, 1, max_level).astype(int)
    near_step = (a0 < np.pi / 2) & (a0 > 0) & (np.abs(raw - 1e-4 - np.round(raw - 1e-4)) < 1e-3)
    return np.where(out, 0, L), near_step & ~out


def single(center, radius, cam=None, **mat):
    cam = cam or Camera(position=(0, 0, 3), target=(0, 0, 0), resolution=(160, 120))
    return Scene("single", cam, Droplets([center], [radius]), material=Material(**mat),
                 environment=Environment(), sun=Sun())
