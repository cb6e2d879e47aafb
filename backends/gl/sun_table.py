"""The sun's tables (shaders/sun_table.glsl). sun_model = physical: a sphere's scattering by
order from backends/gl/sun_phase.py (float64, kept on disk), the total for the shading level of
detail and each order's light and exit point for the resolved droplets' splats. sun_model =
paper: the shading level of detail's table baked once per prepare on the GL device by
shaders/sun_table.comp from the same shading library and defines as the droplet programs, so
it is the paper's full model's own footprint average, not a copy of it."""
from __future__ import annotations

import math
import os

import numpy as np

from . import bake_cache, sun_phase

ANGLES = 64           # texels over 0..180 degrees between view and sun direction (paper)
PHYSICAL_ANGLES = 720 # the same for the physical model (0.25 degrees: its rainbows are sharp)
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
                 bins=MAX_BINS, sizes: dict | None = None, inputs: tuple = (),
                 sun_radius: float = 0.0):
        """sizes: the paper bake's COARSE / REFINE / FINE (shaders/sun_table.comp), to
        measure it; inputs: unused by these tables (they read no texture), taken like
        EnvTable's; sun_radius: the sun's angular radius (rad; the physical model's disc)."""
        lo, hi, self.bins, r_uniform = radius_bins(radii, defines, bins)
        self.uniforms = {"u_sun_table_r": r_uniform, "u_sun_table_bins": self.bins}
        if defines.get("SUN_SPLATS"):
            self._physical(ctx, defines, uniforms, lo, hi, sun_radius)
            return
        sun_only = {k: v for k, v in defines.items()
                    if k in ("HAS_SUN", "HAS_DIFFUSE", "HAS_ABSORPTION", "PATHS_FIRST")}
        defs = {**sun_only, **(sizes or {})}
        keep = {k: v for k, v in uniforms.items()
                if k in ("u_ior", "u_rough", "u_sun_dir", "u_sun_E", "u_diffuse", "u_chi")}
        values = {**keep, "u_angles": angles, "u_bins": self.bins, "u_r_range": (lo, hi)}
        self.angles, self.extra = angles, {}
        shape = (angles, self.bins)
        self.key, (self.texture,) = bake_cache.bake(ctx, "sun_table.comp", defs, values, shape, 1)

    def _physical(self, ctx, defines, uniforms, lo, hi, sun_radius):
        n = self.bins
        radii = [math.exp(lo + (hi - lo) * k / (n - 1)) if n > 1 else math.exp(lo)
                 for k in range(n)]
        chi = uniforms["u_chi"] if defines.get("HAS_ABSORPTION") else (0.0, 0.0, 0.0)
        args = (uniforms["u_ior"], uniforms["u_rough"], sun_radius, radii, chi,
                uniforms["u_diffuse"] if defines.get("HAS_DIFFUSE") else 0.0)
        t = sun_phase.cached(*args, angles=PHYSICAL_ANGLES)
        E = np.asarray(uniforms["u_sun_E"], np.float64)
        self.angles, self.table = t.angles, t
        self.key = bake_cache.key("sun_phase", args, tuple(E), t.angles,
                                  os.environ.get(sun_phase.FAULT, ""))
        a = t.angles

        def rgba(rgb, alpha=None):
            out = np.zeros(rgb.shape[:-1] + (4,), np.float32)
            out[..., :3] = rgb
            out[..., 3] = 1.0 if alpha is None else alpha
            return out

        self.texture = bake_cache.upload(ctx, (a, n), rgba(t.total * E))
        orders = (t.orders * E).reshape(n * sun_phase.ENTRIES, a, 3)
        exit_ = np.zeros((sun_phase.ENTRIES, a, 3))
        exit_[..., :2] = t.exit
        self.extra = {"sun_orders": bake_cache.upload(ctx, (a, n * sun_phase.ENTRIES),
                                                      rgba(orders)),
                      "sun_exit": bake_cache.upload(ctx, (a, sun_phase.ENTRIES), rgba(exit_))}

    def textures(self) -> dict:
        """What the droplet programs read: sampler name -> texture."""
        return {"sun_table": self.texture, **self.extra}

    def read(self) -> np.ndarray:
        """(bins, angles, 3) float32, for tests and measurements."""
        a = np.frombuffer(self.texture.read(), np.float32).reshape(self.bins, self.angles, 4)
        return a[..., :3].copy()
