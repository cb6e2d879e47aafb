"""The shading level of detail's sun table (shaders/sun_table.glsl): baked once per prepare
on the GL device by shaders/sun_table.comp from the same shading library and defines as the
droplet programs, so it is the full model's own footprint average, not a copy of it."""
from __future__ import annotations

import math

import numpy as np

from . import bake_cache

ANGLES = 64           # texels over 0..180 degrees between view and sun direction
MAX_BINS = 4          # radius bins (log-spaced) when the droplets absorb


def radius_bins(radii, defines: dict, bins: int) -> tuple[float, float, int, tuple]:
    """Log-spaced radius bins of a droplet table: (log r_min, log r_max, bins, the shader's
    (offset, scale) of a radius's bin). One bin without absorption: the average of the
    other terms does not depend on the radius."""
    r = np.asarray(radii, np.float64)
    lo, hi = math.log(r.min()), math.log(r.max())
    n = bins if defines.get("HAS_ABSORPTION") and hi - lo > 1e-6 else 1
    return lo, hi, n, (lo, (n - 1) / (hi - lo) if n > 1 else 0.0)


class SunTable:
    def __init__(self, ctx, defines: dict, uniforms: dict, radii, angles=ANGLES,
                 bins=MAX_BINS, sizes: dict | None = None, inputs: tuple = ()):
        """sizes: the bake's COARSE / REFINE / FINE (shaders/sun_table.comp), to measure it;
        inputs: unused by this bake (it reads no texture), taken like EnvTable's."""
        lo, hi, self.bins, r_uniform = radius_bins(radii, defines, bins)
        sun_only = {k: v for k, v in defines.items()
                    if k in ("HAS_SUN", "HAS_DIFFUSE", "HAS_ABSORPTION", "PATHS_FIRST")}
        defs = {**sun_only, **(sizes or {})}
        keep = {k: v for k, v in uniforms.items()
                if k in ("u_ior", "u_rough", "u_sun_dir", "u_sun_E", "u_diffuse", "u_chi")}
        values = {**keep, "u_angles": angles, "u_bins": self.bins, "u_r_range": (lo, hi)}
        self.angles = angles
        self.uniforms = {"u_sun_table_r": r_uniform, "u_sun_table_bins": self.bins}
        shape = (angles, self.bins)
        self.key, (self.texture,) = bake_cache.bake(ctx, "sun_table.comp", defs, values, shape, 1)

    def read(self) -> np.ndarray:
        """(bins, angles, 3) float32, for tests and measurements."""
        a = np.frombuffer(self.texture.read(), np.float32).reshape(self.bins, self.angles, 4)
        return a[..., :3].copy()
