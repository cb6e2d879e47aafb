"""Accuracy figures that measure droplets, not the background around them.

The dilated droplet region of a spray of sub-pixel droplets is mostly background (76 % of its
pixels have no GT coverage at tire spray 10^3), so an image with no droplets scored like the
renderers there. These figures weight by what droplets cover:

- `ssim_cov`: the SSIM map averaged with the GT's droplet coverage as weights (a pixel a
  droplet covers 30 % of counts 0.3);
- `ssim_covered`: the SSIM map over pixels droplets cover at least half of;
- `flip_cov`: FLIP's error map, coverage-weighted;
- `radiance_ratio`: coverage-weighted mean luminance, test / reference;
- per droplet: each visible droplet's integrated luminance over its footprint, minus the same
  pixels of the null image (the scene without droplets), i.e. what the droplet adds; its
  relative error against the reference, summarised (median, p90) and binned by projected
  radius. The null image scores exactly 1 there; a correct image scores its noise.

Each score S is also given normalised as (S - S_null) / (S_floor - S_null): 0 = no better than
drawing no droplets, 1 = as good as the reference can tell (S_floor: what the reference itself
would score against the truth, harness.gt.floor). Not clipped: below 0 is worse than nothing,
above 1 is inside the reference's noise."""
from __future__ import annotations

import math

import numpy as np

from harness.score import metrics

LUMA = np.array([0.2126, 0.7152, 0.0722])
RADIUS_BINS = (0.5, 2.0, 8.0)          # projected radius in px: <0.5, 0.5-2, 2-8, >8
BIN_NAMES = ("<0.5px", "0.5-2px", "2-8px", ">8px")
SCORES = ("ssim_cov", "ssim_covered", "flip_cov")     # the ones normalised against the null
LOWER_IS_BETTER = {"flip_cov"}


def luminance(img) -> np.ndarray:
    return np.asarray(img, np.float64) @ LUMA


def _wmean(x, w):
    s = float(w.sum())
    return float((x * w).sum() / s) if s > 0 else None


def flip_map(test_lin, ref_lin):
    """FLIP's per-pixel error (LDR, on the shared tone map), or None without flip-evaluator."""
    try:
        import flip_evaluator
    except ImportError:
        return None
    err, _, _ = flip_evaluator.evaluate(metrics.tonemap(ref_lin).astype(np.float32),
                                        metrics.tonemap(test_lin).astype(np.float32), "LDR",
                                        applyMagma=False, computeMeanError=False)
    err = np.asarray(err, np.float64)
    return err[..., 0] if err.ndim == 3 else err


def region_scores(test_lin, ref_lin, coverage, with_flip=True, smap=None, fmap=None) -> dict:
    """The coverage-weighted figures of one image against the reference (smap / fmap: its
    SSIM and FLIP maps, where the caller has them already)."""
    cov = np.clip(np.asarray(coverage, np.float64), 0, 1)
    if smap is None:
        _, _, smap = metrics.ssim(test_lin, ref_lin)
    covered = cov >= 0.5
    if fmap is None and with_flip:
        fmap = flip_map(test_lin, ref_lin)
    ref_y = _wmean(luminance(ref_lin), cov)
    return {"ssim_cov": _wmean(smap, cov),
            "ssim_covered": float(smap[covered].mean()) if covered.any() else None,
            "flip_cov": _wmean(fmap, cov) if fmap is not None else None,
            "radiance_ratio": (_wmean(luminance(test_lin), cov) / ref_y
                               if ref_y else None),
            "coverage_sum": float(cov.sum()), "covered_pixels": int(covered.sum())}


def normalise(score, null, floor, lower_is_better=False):
    """(S - S_null) / (S_floor - S_null); None where undefined (no headroom over the null)."""
    if score is None or null is None or floor is None:
        return None
    span = floor - null
    if lower_is_better:
        span = -span
    if not math.isfinite(span) or abs(span) < 1e-9 or span < 0:
        return None
    return float(((score - null) if not lower_is_better else (null - score)) / span)


# --- per-droplet footprints -------------------------------------------------------------------

def projected(scene):
    """Per droplet: pixel centre (x, y), view depth z and projected radius in px (f R / z)."""
    cam = scene.camera
    p = cam.project(scene.droplets.centers)
    f_px = cam.resolution[1] / (2 * math.tan(math.radians(cam.fov_y_deg) / 2))
    z = p[:, 2]
    r = np.where(z > 0, f_px * scene.droplets.radii.astype(np.float64) / np.maximum(z, 1e-12),
                 0.0)
    return p[:, 0], p[:, 1], z, r


def footprints(scene, max_half=512) -> tuple[np.ndarray, np.ndarray]:
    """(ids, radius_px): ids is (H, W), the nearest droplet whose projected disc overlaps
    the pixel (its centre's depth decides), -1 where none. Occluders are not tested: a hidden
    droplet's footprint adds nothing to the reference and is dropped as insignificant."""
    w, h = scene.camera.resolution
    x, y, z, r = projected(scene)
    near = scene.camera.near
    ok = (z > near) & (x + r > 0) & (x - r < w) & (y + r > 0) & (y - r < h)
    idx = np.flatnonzero(ok)
    half = np.minimum(np.ceil(r[idx]).astype(np.int64) + 1, max_half)
    pix, dep, own = [], [], []
    for hsz in np.unique(half):
        sel = idx[half == hsz]
        off = np.arange(-hsz, hsz + 1)
        ox, oy = np.meshgrid(off, off)
        px = np.floor(x[sel])[:, None].astype(np.int64) + ox.ravel()[None]
        py = np.floor(y[sel])[:, None].astype(np.int64) + oy.ravel()[None]
        # distance from the disc centre to the pixel square: it overlaps the disc if < r
        dx = np.maximum(np.abs(x[sel][:, None] - (px + 0.5)) - 0.5, 0)
        dy = np.maximum(np.abs(y[sel][:, None] - (py + 0.5)) - 0.5, 0)
        hit = (dx * dx + dy * dy < r[sel][:, None] ** 2) & (px >= 0) & (px < w) & (py >= 0) \
            & (py < h)
        rows, cols = np.nonzero(hit)
        pix.append(py[rows, cols] * w + px[rows, cols])
        dep.append(z[sel][rows])
        own.append(sel[rows])
    ids = np.full(w * h, -1, np.int64)
    if pix:
        pix, dep, own = np.concatenate(pix), np.concatenate(dep), np.concatenate(own)
        order = np.lexsort((dep, pix))                  # by pixel, then nearest first
        first = np.ones(len(order), bool)
        first[1:] = pix[order][1:] != pix[order][:-1]
        ids[pix[order][first]] = own[order][first]
    return ids.reshape(h, w), r


def contributions(img, null, ids, n) -> np.ndarray:
    """Per droplet: sum over its footprint of luminance(img - null)."""
    m = ids >= 0
    return np.bincount(ids[m], weights=luminance(img)[m] - luminance(null)[m], minlength=n)


def per_droplet(test, ref, null, ids, radius_px, ref_var=None, z=3.0) -> dict:
    """Relative error of each significant droplet's contribution: |c_test - c_ref| / |c_ref|.
    A droplet counts when |c_ref| exceeds z standard errors of the reference over its
    footprint (ref_var: per-pixel variance of the reference, RGB), or 1e-6 without it."""
    n = len(radius_px)
    c_ref = contributions(ref, null, ids, n)
    c_test = contributions(test, null, ids, n)
    m = ids >= 0
    if ref_var is not None:
        se = np.sqrt(np.bincount(ids[m], weights=(np.asarray(ref_var, np.float64)
                                                  @ LUMA ** 2)[m], minlength=n))
    else:
        se = np.zeros(n)
    owned = np.bincount(ids[m], minlength=n) > 0
    sig = owned & (np.abs(c_ref) > np.maximum(z * se, 1e-6))
    err = np.abs(c_test[sig] - c_ref[sig]) / np.abs(c_ref[sig])
    rad = radius_px[sig]
    out = {"droplets": int(sig.sum()), "footprint_droplets": int(owned.sum()),
           **_summary(err)}
    edges = (0.0, *RADIUS_BINS, math.inf)
    out["bins"] = {name: {"droplets": int(((rad >= lo) & (rad < hi)).sum()),
                          **_summary(err[(rad >= lo) & (rad < hi)])}
                   for name, lo, hi in zip(BIN_NAMES, edges[:-1], edges[1:])}
    return out


def _summary(err):
    if not len(err):
        return {"median": None, "p90": None}
    return {"median": float(np.median(err)), "p90": float(np.percentile(err, 90))}
