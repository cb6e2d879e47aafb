"""The environment as Mitsuba sees it: the scene's lat-long bake with the sun painted in as a
small disk of the scene's irradiance."""
from __future__ import annotations

import math

import numpy as np

from scenes import Scene
from scenes import environment as envmod

MAX_ENV_WIDTH = 8192       # 8192 x 4096 RGB float32 = 400 MB; finer only costs memory


def sun_envmap(scene: Scene, min_width: int = envmod.LATLONG_SIZE[0], sky: bool = True):
    """The lat-long bake (sky=False: black, the sun alone) plus a disk of the sun's angular
    radius whose integrated irradiance (on a plane facing it) equals the scene's sun
    irradiance. Texels are small against the disk (4 across its radius, up to MAX_ENV_WIDTH:
    a 0.1 degree sun gets 2.3) so the disk is resolved; the irradiance is exact whatever the
    texel count. The sun is painted only in the rows near it, so memory stays at the image's
    own size."""
    r = math.radians(scene.sun.angular_radius_deg)
    width = min_width
    while 2 * math.pi / width > r / 4 and width < MAX_ENV_WIDTH:
        width *= 2
    height = width // 2
    env = scene.environment
    img = envmod.bake_latlong(env, width, height) if sky and env.type != "none" else \
        np.zeros((height, width, 3), np.float32)
    E = np.asarray(scene.sun.irradiance, np.float64)
    if E.max() <= 0:
        return img
    to_sun = -np.asarray(scene.sun.direction, np.float64)
    to_sun /= np.linalg.norm(to_sun)
    texel = 2 * math.pi / width
    reach = r + 4 * texel                                # the disk and its anti-aliased rim
    theta_sun = math.acos(np.clip(to_sun[1], -1, 1))
    lo = max(0, int((theta_sun - reach) / math.pi * height) - 1)
    hi = min(height, int((theta_sun + reach) / math.pi * height) + 2)
    rows = range(lo, hi)
    dirs = envmod.latlong_dirs(width, height, rows)
    cosg = np.clip(dirs @ to_sun, -1, 1)
    near = cosg > math.cos(reach)
    gamma = np.arccos(cosg[near])
    cover = np.clip((r - gamma) / texel + 0.5, 0.0, 1.0)          # anti-aliased edge
    theta = np.arccos(np.clip(dirs[..., 1][near], -1, 1))
    omega = texel * (math.pi / height) * np.sin(theta)
    weight = (cover * omega * cosg[near]).sum()
    band = img[lo:hi].astype(np.float64)
    band[near] += cover[:, None] * (E / weight)[None, :]
    img[lo:hi] = band
    return img
