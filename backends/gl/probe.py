"""local_env = probe: the opaque scene (occluders and sky, no droplets) rendered every frame
into a cube map seen from the droplets' centroid — six 90-degree faces in one 3 x 2 atlas —
which shaders/probe.glsl looks up parallax-corrected: a ray is followed to a proxy sphere
around the centre (radius: the median over occluders of their nearest vertex's distance)
and the cube is read toward that point, so a droplet away from the centre still sees the
car body where it is."""
from __future__ import annotations

import numpy as np

from scenes import Camera, Scene
from . import OpaqueScene

# face k looks along FACES[k][0] with FACES[k][1] up; tile (k % 3, k // 3) of the atlas
FACES = [((1, 0, 0), (0, 1, 0)), ((-1, 0, 0), (0, 1, 0)), ((0, 1, 0), (0, 0, -1)),
         ((0, -1, 0), (0, 0, 1)), ((0, 0, 1), (0, 1, 0)), ((0, 0, -1), (0, 1, 0))]


def proxy(scene: Scene) -> tuple[np.ndarray, float]:
    """The probe's centre (the droplets' centroid) and proxy radius (0: at infinity)."""
    d = scene.droplets
    c = d.centers.mean(axis=0) if len(d.radii) else np.asarray(scene.camera.target, float)
    near = [np.linalg.norm(o.mesh()[0] - c, axis=1).min() for o in scene.occluders]
    return c.astype(np.float64), float(np.median(near)) if near else 0.0


class Probe:
    def __init__(self, ctx, scene: Scene, n: int):
        self.n = n
        self.center, self.radius = proxy(scene)
        self.opaque = OpaqueScene(ctx, scene, (3 * n, 2 * n))
        c, cam = self.center, scene.camera
        self.cameras = [Camera(position=tuple(c), target=tuple(c + np.asarray(f, float)), up=u,
                               fov_y_deg=90.0, resolution=(n, n), near=min(cam.near, 0.01),
                               far=cam.far) for f, u in FACES]

    def uniforms(self) -> dict:
        bases = [cam.basis() for cam in self.cameras]       # right, up, back
        return {"u_probe_center": tuple(self.center), "u_probe_radius": self.radius,
                "u_probe_n": self.n,
                "u_probe_right": [tuple(b[0]) for b in bases],
                "u_probe_up": [tuple(b[1]) for b in bases],
                "u_probe_fwd": [tuple(-b[2]) for b in bases]}

    def draw(self):
        self.opaque.fbo.clear(0, 0, 0, 1, depth=1.0)
        n = self.n
        for k, cam in enumerate(self.cameras):
            self.opaque.draw(viewport=((k % 3) * n, (k // 3) * n, n, n), camera=cam)

    @property
    def texture(self):
        return self.opaque.color
