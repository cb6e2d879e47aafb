"""Helpers for GL tests: render a scene in-process, the float64 LOD formula, scene builders."""
from backends.gl.lod import levels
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
    return levels(scene, lod_px, max_level)


def single(center, radius, cam=None, **mat):
    cam = cam or Camera(position=(0, 0, 3), target=(0, 0, 0), resolution=(160, 120))
    return Scene("single", cam, Droplets([center], [radius]), material=Material(**mat),
                 environment=Environment(), sun=Sun())
