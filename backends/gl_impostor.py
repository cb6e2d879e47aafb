"""gl-impostor: ray-cast sphere impostors, the technique most particle renderers use (VTK,
Mol*, OVITO, MegaMol). A geometry shader expands each droplet to the exact screen bounds of
its projected sphere; the fragment shader intersects the pixel's ray with the sphere and
shades the exact front point with the same library as gl-tess, so gl-tess vs gl-impostor is
the tessellation error and gl-impostor vs the ground truth the shading-model error."""
from __future__ import annotations

from .gl.droplets import GLDropletBackend


class GLImpostorBackend(GLDropletBackend):
    stages = dict(vertex_shader="droplet_tess.vert", geometry_shader="impostor.geom",
                  fragment_shader="impostor.frag")
    draw_mode = "POINTS"
