"""Where the reference's samples go: every droplet score reads the reference only near the
droplets, so those pixels get the full spp and the rest a share of it.

The droplet figures (ssim_cov and ssim_covered, flip_cov, the luminance ratio, the per-droplet
error) read the reference at pixels a droplet covers, through SSIM's window (radius 5 px at
sigma 1.5, plus the droplet mask's 2 px rims) and FLIP's filters (radius 10 px at its default
67 pixels per degree). So a pixel farther than MARGIN_PX from every droplet's projected disc
never enters them, and rendering it at the full spp only adds time: at tire spray 10^3,
640x360, 79 % of the frame. The full-frame SSIM and PSNR do read those pixels, at the share's
spp (the floor measures droplet scores only)."""
from __future__ import annotations

import math

import numpy as np

from scenes import Scene

from . import arrays

MARGIN_PX = 12            # FLIP's 10 px and SSIM's 5 + 2 px, with a pixel to spare
MAX_LANES = 1 << 24       # samples traced at once (mi.render's wavefront is spp * pixels)


def region(scene: Scene, margin_px: float = MARGIN_PX) -> np.ndarray:
    """(H, W) bool: pixels within margin_px of some droplet's silhouette (a bound on it: twice
    the disc f R / (z - R), which holds off axis out to 45 degrees; a droplet that reaches the
    camera's near plane marks the whole frame). Occluders are ignored (conservative)."""
    cam = scene.camera
    w, h = cam.resolution
    out = np.zeros((h, w), bool)
    if not scene.count:
        return out
    p = cam.project(scene.droplets.centers)
    z, rad = p[:, 2], scene.droplets.radii.astype(np.float64)
    f_px = h / (2 * math.tan(math.radians(cam.fov_y_deg) / 2))
    if np.any((z - rad < cam.near) & (z + rad > 0)):
        return ~out
    front = z > 0
    b = 2 * f_px * rad[front] / (z[front] - rad[front])
    x0 = np.floor(p[front, 0] - b).astype(np.int64)
    x1 = np.floor(p[front, 0] + b).astype(np.int64)
    y0 = np.floor(p[front, 1] - b).astype(np.int64)
    y1 = np.floor(p[front, 1] + b).astype(np.int64)
    ok = (x1 >= 0) & (x0 < w) & (y1 >= 0) & (y0 < h)
    x0, x1 = np.clip(x0[ok], 0, w - 1), np.clip(x1[ok], 0, w - 1) + 1
    y0, y1 = np.clip(y0[ok], 0, h - 1), np.clip(y1[ok], 0, h - 1) + 1
    diff = np.zeros((h + 1, w + 1), np.int64)        # each box as a 2-D difference
    for ys, xs, sign in ((y0, x0, 1), (y0, x1, -1), (y1, x0, -1), (y1, x1, 1)):
        np.add.at(diff, (ys, xs), sign)
    boxes = diff.cumsum(0).cumsum(1)[:h, :w] > 0
    if not boxes.any():
        return out
    return dilate(boxes, margin_px)


def dilate(mask: np.ndarray, radius: float) -> np.ndarray:
    """(H, W) bool: pixels whose centre is within `radius` of some True pixel's centre, the
    same set as scipy's distance_transform_edt(~mask) <= radius (a test holds them equal),
    without importing scipy.ndimage (0.46 s, paid by every GT process): the mask dilated by
    the disc, as one horizontal dilation per row offset of the disc."""
    h, w = mask.shape
    r = int(math.floor(radius))
    out = np.zeros_like(mask)
    csum = np.zeros((h, w + 2 * r + 1), np.int32)     # row prefix sums, r columns of padding
    np.cumsum(mask, axis=1, out=csum[:, r + 1:r + 1 + w])
    csum[:, r + 1 + w:] = csum[:, r + w:r + 1 + w]
    wide = {}
    for dy in range(-r, r + 1):
        # the widest dx with hypot(dx, dy) <= radius (as the transform computes it, in float64)
        k = next(k for k in range(r, -2, -1) if k < 0 or math.sqrt(k * k + dy * dy) <= radius)
        if k < 0 or abs(dy) >= h:
            continue
        if k not in wide:           # a True pixel within k columns: a window sum over 2k + 1
            wide[k] = csum[:, r + 1 + k:r + 1 + k + w] - csum[:, r - k:r - k + w] > 0
        src = wide[k]
        if dy >= 0:
            out[dy:] |= src[:h - dy]
        else:
            out[:h + dy] |= src[-dy:]
    return out


def sample_counts(near: np.ndarray, spp: int, share: float) -> np.ndarray:
    """(H, W) samples per pixel: spp in the region `near`, max(1, round(share * spp))
    elsewhere; spp everywhere where no droplet is in view (nothing to focus on)."""
    if share >= 1 or not near.any():
        return np.full(near.shape, spp, np.int64)
    return np.where(near, spp, max(1, round(share * spp))).astype(np.int64)


def _pass_seed(seed: int, k: int) -> int:
    """Pass k > 0 of one render: a seed no other render uses (a 32-bit mix; pass 0 is seed)."""
    if k == 0:
        return seed
    x = (seed * 0x9E3779B1 + k * 0x85EBCA6B + 0x632BE59B) & 0xFFFFFFFF
    x ^= x >> 16
    x = (x * 0x7FEB352D) & 0xFFFFFFFF
    return int(x ^ (x >> 15))


def pixel_offsets(mi, dr, pixel, rank, seed: int):
    """Where in its pixel sample `rank` of pixel `pixel` goes: the 2-D Sobol points (0, 2)
    sequence, digitally shifted per pixel and render by a hash of (pixel, seed). A pixel's
    first 2^m samples then hold one point in every elementary interval of area 2^-m (a
    droplet edge's coverage converges as N^-3/4 instead of N^-1/2), and each point alone is
    uniform over the pixel, so the mean stays unbiased and shards of other seeds independent."""
    # 16 rounds: at TEA's default 4, consecutive pixels' hashes correlate (0.44, measured)
    s0, s1 = mi.sample_tea_32(pixel, dr.opaque(mi.UInt32, seed & 0xFFFFFFFF), 16)
    return mi.Vector2f(mi.radical_inverse_2(rank, s0), mi.sobol_2(rank, s1))


def render(mi, dr, mi_scene, counts: np.ndarray, seed: int) -> np.ndarray:
    """(H, W, 3) float32: the mean of counts[y, x] samples of each pixel through the scene's
    integrator, with mi.render's primary rays and box filter (one pixel per sample), the
    pixel positions stratified (pixel_offsets)."""
    h, w = counts.shape
    sensor, integ = mi_scene.sensors()[0], mi_scene.integrator()
    flat = counts.ravel()
    pix = np.repeat(np.arange(flat.size, dtype=np.uint32), flat)
    rank = np.arange(pix.size, dtype=np.int64) - np.repeat(np.cumsum(flat) - flat, flat)
    acc = np.zeros((3, flat.size))
    for k, start in enumerate(range(0, pix.size, MAX_LANES)):
        chunk = pix[start:start + MAX_LANES]
        sampler = sensor.sampler().clone()
        sampler.seed(dr.opaque(mi.UInt32, _pass_seed(seed, k)), chunk.size)
        idx = arrays.flat(mi.UInt32, chunk, np.uint32)
        j = arrays.flat(mi.UInt32, rank[start:start + MAX_LANES], np.uint32)
        off = pixel_offsets(mi, dr, idx, j, seed)
        pos = mi.Vector2f(mi.Float(idx % w), mi.Float(idx // w)) + off
        ray, weight = sensor.sample_ray_differential(
            time=sensor.shutter_open(), sample1=0.0,
            sample2=pos * mi.ScalarVector2f(1.0 / w, 1.0 / h), sample3=mi.Vector2f(0.5))
        L, _, _ = integ.sample(mi_scene, sampler, ray, None, mi.Bool(True))
        L = L * weight                             # 'valid' is the film's alpha, not a mask
        dr.eval(L)                                         # one kernel for the three channels
        for c in range(3):
            acc[c] += np.bincount(chunk, weights=np.array(L[c], np.float64),
                                  minlength=flat.size)
    return (acc / flat).T.reshape(h, w, 3).astype(np.float32)
