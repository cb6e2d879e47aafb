"""gl-impostor: ray-cast sphere impostors, the technique most particle renderers use (VTK,
Mol*, OVITO, MegaMol). Each droplet covers the exact screen bounds of its projected sphere —
as a point sprite drawn by the vertex shader alone (the default), or as a quad a geometry
shader emits; the fragment shader intersects the pixel's ray with the sphere and shades the
exact front point with the same library as gl-tess, so gl-tess vs gl-impostor is the
tessellation error and gl-impostor vs the ground truth the shading-model error."""
from __future__ import annotations

import numpy as np

from .base import Option
from .gl.droplets import GLDropletBackend, GroupSpec
from .gl.lod import impostor_side_px

QUAD = dict(vertex_shader="droplet_tess.vert", geometry_shader="impostor.geom",
            fragment_shader="impostor.frag")
SPRITE = dict(vertex_shader="impostor_sprite.vert", fragment_shader="impostor.frag")


class GLImpostorBackend(GLDropletBackend):
    stages = QUAD
    draw_mode = "POINTS"
    options = {
        # llvmpipe 22.3, tire spray 10^6 at 1280x720: 3.7 s per frame as sprites, 5.2 s as
        # geometry-shader quads (the same image; docs/measurements/speed-tire-spray-1280x720.md)
        "impostor": Option("sprite", "how a droplet becomes fragments: 'sprite' (a point "
                           "sprite sized in the vertex shader; droplets larger than the "
                           "driver's largest point fall back to quads) or 'quad' (a geometry "
                           "shader emits the bounding quad)", str, choices=("sprite", "quad")),
    }

    def groups(self, scene, settings):
        ids = np.arange(scene.count)
        if settings["impostor"] == "quad":
            return [GroupSpec("quads", ids, QUAD, "POINTS", {})]
        hi = self.ctx.info["GL_POINT_SIZE_RANGE"][1]
        margin = float(self.ctx.info["GL_POINT_SIZE_GRANULARITY"])
        grow = 0.55 if settings["coverage"] == "analytic" else 0.0
        # half the largest point: the float32 bounds on the GPU never come near it
        big = impostor_side_px(scene, self.size, grow) + margin > 0.5 * hi
        # the sprite's vertex stage sets up each droplet's sun splats once for its fragments
        # (21 table reads a fragment: the droplet pass of tire spray 10^6 at 1280x720 took
        # 608-678 ms with them, 427-514 without, llvmpipe)
        return [GroupSpec("sprites", ids[~big], SPRITE, "POINTS", {"SUN_SPLATS_FLAT": True},
                          {"u_point_margin_px": margin}),
                GroupSpec("quads", ids[big], QUAD, "POINTS", {})]
