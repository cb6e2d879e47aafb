"""The level of detail of shaders/lod.glsl, mirrored on the CPU in float64: used to size
draw batches and by tests to check the GPU's primitive counts against the formula."""
from __future__ import annotations

import math

import numpy as np


def effective_distance(c):
    """d_eff = z^2 / |c| of view-space centres c (an off-axis sphere projects stretched by
    1 / cos^2); 0 at or behind the eye plane."""
    z = -c[:, 2]
    return np.where(z > 0, z * z / np.maximum(np.linalg.norm(c, axis=1), 1e-300), 0.0)


def levels(scene, lod_px=0.5, max_level=64):
    """Tess level per droplet (0 = culled by the frustum test), and a mask of droplets whose
    level sits within rounding of a step (float32 on the GPU may land on either side)."""
    cam = scene.camera
    c = cam.to_view(scene.droplets.centers)
    R = scene.droplets.radii.astype(np.float64)
    z = -c[:, 2]
    ty = math.tan(math.radians(cam.fov_y_deg) / 2)
    tx = ty * cam.aspect
    out = (z + R < cam.near) | (z - R > cam.far)
    for sgn in (1, -1):
        out |= (sgn * c[:, 0] - tx * z) / math.sqrt(1 + tx * tx) > R
        out |= (sgn * c[:, 1] - ty * z) / math.sqrt(1 + ty * ty) > R
    d_eff = effective_distance(c)
    x = lod_px * d_eff / (R * cam.px_scale)
    a0 = 4 * np.arcsin(np.minimum(1.0, np.sqrt(0.5 * x)))
    with np.errstate(divide="ignore"):
        raw = 1 / np.tan(0.5 * a0)
    L = np.where(a0 >= np.pi / 2, 1, np.where(a0 <= 0, max_level, np.ceil(raw - 1e-4)))
    L = np.clip(L, 1, max_level).astype(int)
    near_step = (a0 < np.pi / 2) & (a0 > 0) & (np.abs(raw - 1e-4 - np.round(raw - 1e-4)) < 1e-3)
    return np.where(out, 0, L), near_step & ~out


def projected_radius_px(scene):
    """Each droplet's projected radius in output pixels, R / d_eff * px_scale (the level of
    detail's estimate); infinite at or behind the eye plane."""
    cam = scene.camera
    d_eff = effective_distance(cam.to_view(scene.droplets.centers))
    with np.errstate(divide="ignore"):
        return np.where(d_eff > 0, scene.droplets.radii / d_eff * cam.px_scale, np.inf)


def impostor_side_px(scene, size, grow_px=0.0):
    """Longer side in pixels of each droplet's impostor rectangle on a size[0] x size[1]
    target (shaders/impostor_bounds.glsl in float64: tangent-plane bounds, grown by grow_px,
    clamped to the screen); the whole screen for a droplet that reaches the eye plane."""
    cam = scene.camera
    c = cam.to_view(scene.droplets.centers)
    R = scene.droplets.radii.astype(np.float64)
    ty = math.tan(math.radians(cam.fov_y_deg) / 2)
    scale = (1 / (ty * cam.aspect), 1 / ty)
    side = np.zeros(len(R))
    for axis in (0, 1):
        x, z = c[:, axis], c[:, 2]
        L2 = x * x + z * z
        L = np.sqrt(L2)
        t = np.sqrt(np.maximum(L2 - R * R, 0))
        cs, sn = t / L, R / L
        ends = []
        for sgn in (1, -1):
            rx, rz = x * cs - sgn * z * sn, sgn * x * sn + z * cs
            with np.errstate(divide="ignore", invalid="ignore"):
                ends.append(np.where(rz < 0, scale[axis] * rx / -rz, np.nan))
        lo = np.minimum(*ends) - 2 * grow_px / size[axis]
        hi = np.maximum(*ends) + 2 * grow_px / size[axis]
        span = np.clip(hi, -1, 1) - np.clip(lo, -1, 1)
        side = np.maximum(side, 0.5 * span * size[axis])
    return np.where(-c[:, 2] - R <= 1e-6, float(max(size)), np.nan_to_num(side, nan=max(size)))
