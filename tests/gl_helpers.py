"""Helpers for GL tests: render a scene in-process, scene builders, the exact silhouette."""
import numpy as np

from backends.gl.culling import MODES
from backends.gl_tess import GLTessBackend
from scenes import Camera, Droplets, Environment, Material, Scene, Sun

CULLING_MODES = tuple(m for m in MODES if m != "none")     # the modes that cull


def render(scene, backend=GLTessBackend, **settings):
    b = backend()
    s = b.settings({"warmup": 0, "frames": 1, **settings})
    b.prepare(scene, s)
    try:
        return b.render()
    finally:
        b.close()


def single(center, radius, cam=None, **mat):
    cam = cam or Camera(position=(0, 0, 3), target=(0, 0, 0), resolution=(160, 120))
    return Scene("single", cam, Droplets([center], [radius]), material=Material(**mat),
                 environment=Environment(), sun=Sun())


def silhouette_distance_px(scene, k=0):
    """Signed distance (px, > 0 outside) of each pixel centre to the exact perspective
    silhouette of droplet k: angular distance over its local pixel gradient."""
    cam = scene.camera
    w, h = cam.resolution
    C = scene.droplets.centers[k].astype(np.float64)
    R = float(scene.droplets.radii[k])
    eye = np.asarray(cam.position, np.float64)
    D = np.linalg.norm(C - eye)
    axis = (C - eye) / D
    rho = np.arcsin(R / D)

    def f(px, py):
        d = cam.pixel_rays(px, py)
        return np.arccos(np.clip(d @ axis, -1, 1)) - rho

    py, px = np.mgrid[0:h, 0:w] + 0.5
    e = 0.25
    gx = (f(px + e, py) - f(px - e, py)) / (2 * e)
    gy = (f(px, py + e) - f(px, py - e)) / (2 * e)
    return f(px, py) / np.hypot(gx, gy)
