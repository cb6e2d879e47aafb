"""The light between droplets' medium (interdroplet = medium, shaders/interdroplet.glsl): the
droplets' cross-section per volume, sigma = sum of pi r^2 / cell volume, on a grid of cubic
cells over their box, as a 3D texture read by cell. Droplets larger than a quarter cell are
left out: a grid cannot say which rays one of them stops. Built once per prepare, with the
fields each droplet reads (bake_light)."""
from __future__ import annotations

import numpy as np

from . import bind, compute, set_uniforms

MIN_CELLS, MAX_CELLS = 8, 64     # cells along the box's longest side
# droplets up to this radius, in cells, are in the medium; a field at a cell centre counts the
# droplets of its cell, so one of this radius dims its own light by up to pi/32 in depth
R_MAX_CELLS = 0.25


def cells_for(count: int) -> int:
    """About N^(1/3) cells along the longest side: a cell of a spray's sheets then holds a
    few droplets (finer is noisier, coarser smears the sheets)."""
    return int(np.clip(round(max(count, 1) ** (1.0 / 3.0)), MIN_CELLS, MAX_CELLS))


def grid(centers, radii, cells: int):
    """(sigma (nz, ny, nx) float32 per length, lo (3,), cell side h, r_max): cubic cells over
    the droplets' box and one empty cell on every side."""
    c, r = np.asarray(centers, np.float64), np.asarray(radii, np.float64)
    lo, hi = c.min(0) - r.max(), c.max(0) + r.max()
    h = max(float((hi - lo).max()) / cells, 1e-9)
    shape = np.ceil((hi - lo) / h).astype(int).clip(1) + 2
    lo = 0.5 * (lo + hi) - 0.5 * h * shape
    r_max = R_MAX_CELLS * h
    small = r <= r_max
    i = np.clip(np.floor((c[small] - lo) / h).astype(int), 0, shape - 1)
    flat = i[:, 0] + shape[0] * (i[:, 1] + shape[1] * i[:, 2])
    area = np.bincount(flat, weights=np.pi * r[small] ** 2, minlength=int(np.prod(shape)))
    sigma = (area / h ** 3).reshape(shape[2], shape[1], shape[0]).astype(np.float32)
    return sigma, lo, h, r_max


class Medium:
    def __init__(self, ctx, centers, radii, cells: int | None = None):
        self.sigma, lo, h, r_max = grid(centers, radii, cells or cells_for(len(radii)))
        nz, ny, nx = self.sigma.shape
        self.texture = ctx.texture3d((nx, ny, nz), 1, self.sigma.tobytes(), dtype="f4")
        self.uniforms = {"u_medium_lo": tuple(lo), "u_medium_h": h, "u_medium_rmax": r_max}

    def bake_light(self, ctx, defines: dict, uniforms: dict, env_table, radii,
                   trace=None) -> None:
        """The fields each droplet reads (shaders/medium_light.comp): the cloud's light and
        the mean transmittance, and the sun's transmittance, per cell, from the environment
        table (gl/env_table.py); with local_env = trace (trace: gl/occluder_trace.py), the
        droplets met refract the occluders beyond them."""
        keep = ("HAS_ENV", "HAS_ABSORPTION", "COMPOSITE_OPAQUE", "HAS_SUN", "LOCAL_TRACE")
        prog = compute(ctx, "medium_light.comp",
                       {**{k: v for k, v in defines.items() if k in keep},
                        "INTERDROPLET": True, "MEDIUM_FIELD_BAKE": True})
        r = np.asarray(radii, np.float64)
        small = r[r <= self.uniforms["u_medium_rmax"]]
        values = {**uniforms, **env_table.uniforms, **self.uniforms,
                  "u_radius": float(np.median(small if len(small) else r))}
        set_uniforms(prog, {k: v for k, v in values.items() if prog.get(k, None) is not None})
        nz, ny, nx = self.sigma.shape
        light = ctx.buffer(reserve=16 * self.sigma.size)
        sun = ctx.buffer(reserve=4 * self.sigma.size)
        light.bind_to_storage_buffer(0)
        sun.bind_to_storage_buffer(1)
        bind({"medium": self.texture, "env_table": env_table.color,
              "env_table_t": env_table.transmit,
              **(trace.textures() if defines.get("LOCAL_TRACE") else {})})
        prog.run(-(-nx // 4), -(-ny // 4), -(-nz // 4))
        ctx.memory_barrier()
        self.light = ctx.texture3d((nx, ny, nz), 4, dtype="f4")
        self.sun = ctx.texture3d((nx, ny, nz), 1, dtype="f4")
        self.light.write(light)
        self.sun.write(sun)
        for t in (self.light, self.sun):
            t.repeat_x = t.repeat_y = t.repeat_z = False
        light.release()
        sun.release()
