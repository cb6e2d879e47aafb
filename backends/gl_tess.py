"""gl-tess: the paper's OpenGL tessellation pipeline. One patch vertex per droplet; the
control shader picks the level of detail from the droplet's angular size, the evaluation
shader makes its front cap, the fragment shader shades it with the shared library."""
from __future__ import annotations

from .base import Option
from .gl import GL_MAX_TESS_GEN_LEVEL, get_integer
from .gl.droplets import GLDropletBackend
from .gl.lod import levels


class GLTessBackend(GLDropletBackend):
    stages = dict(vertex_shader="droplet_tess.vert", tess_control_shader="droplet_tess.tesc",
                  tess_evaluation_shader="droplet_tess.tese",
                  fragment_shader="droplet_tess.frag")
    draw_mode = "PATCHES"
    options = {
        "lod_px": Option(0.5, "allowed silhouette error in output pixels (paper: delta p)",
                         float, lo=0.01, hi=1000),
        "fixed_level": Option(0, "tess level for every droplet; 0 = level of detail", int,
                              lo=0, hi=64),
        "orientation": Option("eye", "front cap faces the eye (exact silhouette) or the "
                              "camera's view z (the paper)", str, choices=("eye", "paper")),
        "shading_point": Option("sphere", "where a fragment is shaded: 'sphere' (the view "
                                "ray's hit on the sphere) or 'facet' (the paper: the facet "
                                "point, normal from the centre)", str,
                                choices=("sphere", "facet")),
        "draw_vertices": Option(65535, "split droplet draws so one draw tessellates at most "
                                "this many vertices (Mesa llvmpipe 22.3 corrupts larger "
                                "draws); 0 = never split", int, lo=0, hi=2**31 - 1),
    }

    def defines(self, settings):
        return {"ORIENT_PAPER": settings["orientation"] == "paper",
                "SHADE_ON_SPHERE": settings["shading_point"] == "sphere"}

    def uniforms(self, scene, settings):
        return {"u_lod_px": settings["lod_px"], "u_fixed_level": settings["fixed_level"],
                "u_px_scale": scene.camera.px_scale,
                "u_target_px_scale": scene.camera.px_scale * settings["supersample"]}

    def patch_batch(self, scene, settings):
        """A draw of n patches at level L makes n (L+1)^2 vertices; the largest level comes
        from the same LOD formula on the CPU (+1 for float32 rounding)."""
        limit = settings["draw_vertices"]
        if limit <= 0 or scene.count == 0:
            return max(scene.count, 1)
        top = get_integer(GL_MAX_TESS_GEN_LEVEL)
        if settings["fixed_level"] > 0:
            lmax = min(settings["fixed_level"], top)
        else:
            lmax = min(int(levels(scene, settings["lod_px"], top)[0].max()) + 1, top)
        return max(1, min(scene.count, limit // (lmax + 1) ** 2))

    def extra_counts(self):
        return {"max_tess_level": get_integer(GL_MAX_TESS_GEN_LEVEL)}
