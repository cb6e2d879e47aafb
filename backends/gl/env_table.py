"""The per-droplet level of detail's environment table (shaders/droplet_flat.glsl): baked once
per prepare on the GL device by shaders/env_table.comp from the same shading library and
defines as the droplet programs (without the sun and the local scene), so each level-of-detail
droplet is shaded once, in the vertex stage, by the full model's own average over its disc.
The environment depends on elevation only (scenes/environment.py), so the table is a
function of the view direction's polar angle and of the radius."""
from __future__ import annotations

import numpy as np

from . import UNIT, bake_cache
from .sun_table import MAX_BINS, radius_bins

POLAR = 64            # texels over 0..180 degrees from +y (the average is smooth in it)
SYMMETRIC = ("sky", "none")    # environment types that depend on elevation only: another
                               # type keeps the environment per pixel (droplets.py)


class EnvTable:
    def __init__(self, ctx, defines: dict, uniforms: dict, radii, polar=POLAR, bins=MAX_BINS,
                 sizes: dict | None = None, medium: int = 0, inputs: tuple = ()):
        """sizes: the bake's RINGS / SECTORS (shaders/env_table.comp), to measure it.
        medium 1 / 2: the light between droplets' tables instead (shaders/droplet_flat.glsl):
        a droplet each of whose rays meets another droplet, which sends its environment
        terms (1, read from the environment table, bound) or its sun (2, from the sun
        table, bound; symmetric about the sun's axis, so baked with the sun along +y and
        read by the view's angle from the sun); `uniforms` then has those tables'
        uniforms. inputs: what the textures bound for the bake hold (the environment's
        digest, the tables' keys), for bake_cache."""
        lo, hi, self.bins, r_uniform = radius_bins(radii, defines, bins)
        env_only = {k: v for k, v in defines.items()
                    if k in ("HAS_ENV", "HAS_ABSORPTION", "COMPOSITE_OPAQUE", "ENV_ORDERS")}
        if medium:
            env_only.update(INTERDROPLET=True, MEDIUM_BAKE=medium)
        defs = {**env_only, **(sizes or {})}
        tables = {k: v for k, v in uniforms.items() if k.startswith(("u_env_table_",
                                                                     "u_sun_table_"))}
        values = {"u_env": UNIT["env"], "u_ior": uniforms["u_ior"], "u_chi": uniforms["u_chi"],
                  "u_sun_dir": (0.0, 1.0, 0.0), **tables,
                  "u_texels": (polar, self.bins), "u_r_range": (lo, hi)}
        shape = (polar, self.bins)
        self.shape = shape
        self.uniforms = {"u_env_table_r": r_uniform, "u_env_table_bins": self.bins}
        self.key, (self.color, self.transmit) = bake_cache.bake(
            ctx, "env_table.comp", defs, values, shape, 2, (inputs,))

    def read(self) -> tuple[np.ndarray, np.ndarray]:
        """(colour, transmittance), each (bins, polar, 3) float32, for tests."""
        w, b = self.shape
        return tuple(np.frombuffer(t.read(), np.float32).reshape(b, w, 4)[..., :3].copy()
                     for t in (self.color, self.transmit))
