"""The environment as Mitsuba sees it: the scene's lat-long bake with the sun painted in as a
small disk of the scene's irradiance, and that disk alone as a lookup (SunDisc)."""
from __future__ import annotations

import math

import numpy as np

from scenes import Scene
from scenes import environment as envmod

MAX_ENV_WIDTH = 8192       # 8192 x 4096 RGB float32 = 400 MB; finer only costs memory


def _width(scene: Scene, min_width: int) -> int:
    """Texels small against the disk: 4 across its radius, up to MAX_ENV_WIDTH (a 0.1 degree
    sun gets 2.3), so the disk is resolved."""
    r = math.radians(scene.sun.angular_radius_deg)
    width = min_width
    while 2 * math.pi / width > r / 4 and width < MAX_ENV_WIDTH:
        width *= 2
    return width


def _sun_band(scene: Scene, width: int, height: int):
    """(first row, (rows, width, 3) float64) the disk adds to a width x height lat-long map,
    or None without a sun: a disk of the sun's angular radius whose integrated irradiance (on
    a plane facing it) equals the scene's sun irradiance, whatever the texel count. Only the
    rows near the sun, so memory stays at the image's own size."""
    E = np.asarray(scene.sun.irradiance, np.float64)
    if E.max() <= 0:
        return None
    r = math.radians(scene.sun.angular_radius_deg)
    to_sun = -np.asarray(scene.sun.direction, np.float64)
    to_sun /= np.linalg.norm(to_sun)
    texel = 2 * math.pi / width
    reach = r + 4 * texel                                # the disk and its anti-aliased rim
    theta_sun = math.acos(np.clip(to_sun[1], -1, 1))
    lo = max(0, int((theta_sun - reach) / math.pi * height) - 1)
    hi = min(height, int((theta_sun + reach) / math.pi * height) + 2)
    dirs = envmod.latlong_dirs(width, height, range(lo, hi))
    cosg = np.clip(dirs @ to_sun, -1, 1)
    near = cosg > math.cos(reach)
    gamma = np.arccos(cosg[near])
    cover = np.clip((r - gamma) / texel + 0.5, 0.0, 1.0)          # anti-aliased edge
    theta = np.arccos(np.clip(dirs[..., 1][near], -1, 1))
    omega = texel * (math.pi / height) * np.sin(theta)
    weight = (cover * omega * cosg[near]).sum()
    band = np.zeros((hi - lo, width, 3))
    band[near] = cover[:, None] * (E / weight)[None, :]
    return lo, band


def sun_envmap(scene: Scene, min_width: int = envmod.LATLONG_SIZE[0], sky: bool = True):
    """The lat-long bake (sky=False: black, the sun alone) plus the sun's disk (_sun_band)."""
    width = _width(scene, min_width)
    height = width // 2
    env = scene.environment
    img = envmod.bake_latlong(env, width, height) if sky and env.type != "none" else \
        np.zeros((height, width, 3), np.float32)
    sun = _sun_band(scene, width, height)
    if sun is not None:
        lo, band = sun
        img[lo:lo + len(band)] = img[lo:lo + len(band)].astype(np.float64) + band
    return img


class SunDisc:
    """How much of the environment's radiance in a direction is the sun's: sun_envmap's disk
    alone, looked up as Mitsuba 3.9.1's envmap emitter looks up its texels
    (src/emitters/envmap.cpp: a one-column halo on each side, bilinear, clamped), so that the
    environment's radiance less this is its sky to the bit (tests/test_sun_nee.py holds it
    equal to an envmap of the disk alone). A texture rather than a second envmap emitter,
    which would also build a sampling distribution over every texel that nothing samples:
    0.16 s instead of 0.67 s and half a GB of page faults at a 0.5 degree sun."""

    def __init__(self, mi, scene: Scene):
        import drjit as dr
        self.mi, self.dr = mi, dr
        w = _width(scene, envmod.LATLONG_SIZE[0])              # sun_envmap's texels
        self.res = (w, w // 2)
        data = np.zeros((w // 2, w + 2, 3), np.float32)
        sun = _sun_band(scene, w, w // 2)
        if sun is not None:
            lo, band = sun
            rows = data[lo:lo + len(band)]
            rows[:, 1:-1] = band
            rows[:, 0], rows[:, -1] = rows[:, -2], rows[:, 1]        # the halo columns
        self.texture = mi.Texture2f(mi.TensorXf(data), True, True, dr.FilterMode.Linear,
                                    dr.WrapMode.Clamp)

    def _lookup(self, uv, active):
        dr, (w, h) = self.dr, self.res
        u, v = uv.x - dr.floor(uv.x), dr.clip(uv.y, 0.0, 1.0)
        pos = self.mi.Point2f(dr.fma(u, float(w), 1.0) / float(w + 2),
                              dr.fma(v, float(h - 1), 0.5) / float(h))
        return self.mi.Color3f(self.texture.eval(pos, active))

    def eval(self, si, active=True):
        """The emitter's eval: the radiance toward -si.wi."""
        dr, v = self.dr, -si.wi
        uv = self.mi.Point2f(dr.atan2(v.x, -v.z) * dr.inv_two_pi, dr.safe_acos(v.y) * dr.inv_pi)
        return self._lookup(uv, active)

    def eval_direction(self, it, ds, active=True):
        """The emitter's eval_direction: the radiance of a direction sample (its uv)."""
        return self._lookup(ds.uv, active)
