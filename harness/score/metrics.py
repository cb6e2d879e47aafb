"""Image metrics on the one shared tone map (backends.display); SSIM with fixed
data range and Gaussian weights (scikit-image), PSNR."""
from __future__ import annotations

import numpy as np

from backends.display import EXPOSURE, tonemap  # noqa: F401 (the metrics' tone map)

SSIM_ARGS = dict(data_range=1.0, gaussian_weights=True, sigma=1.5, use_sample_covariance=False,
                 channel_axis=-1)


def droplet_mask(coverage: np.ndarray, dilate_px: int = 2) -> np.ndarray:
    """Pixels any droplet covers (any fraction), dilated slightly so rims count."""
    from scipy.ndimage import binary_dilation
    from skimage.morphology import disk
    m = np.asarray(coverage) > 0
    return binary_dilation(m, disk(dilate_px).astype(bool)) if dilate_px > 0 else m


def ssim(a_lin, b_lin, mask=None, exposure: float = EXPOSURE):
    """(full-frame SSIM, droplet-region SSIM or None, SSIM map) on the shared tone map."""
    from skimage.metrics import structural_similarity
    # float32: half the time of float64 (its 5 Gaussian filters a channel), SSIM within 1e-6
    a, b = (tonemap(x, exposure).astype(np.float32) for x in (a_lin, b_lin))
    full, smap = structural_similarity(a, b, full=True, **SSIM_ARGS)
    smap = smap.mean(axis=-1)
    region = float(smap[mask].mean()) if mask is not None and mask.any() else None
    return float(full), region, smap


def psnr(a_lin, b_lin, exposure: float = EXPOSURE) -> float:
    d = np.mean((tonemap(a_lin, exposure) - tonemap(b_lin, exposure)) ** 2)
    return float("inf") if d == 0 else float(10 * np.log10(1.0 / d))


def flip(test_lin, ref_lin, exposure: float = EXPOSURE):
    """Mean FLIP (LDR, on the shared tone map) if flip-evaluator is installed, else None."""
    try:
        import flip_evaluator
    except ImportError:
        return None
    _, mean, _ = flip_evaluator.evaluate(tonemap(ref_lin, exposure).astype(np.float32),
                                         tonemap(test_lin, exposure).astype(np.float32), "LDR")
    return float(mean)


def compare(test_lin, ref_lin, mask=None) -> dict:
    full, region, _ = ssim(test_lin, ref_lin, mask)
    return {"ssim": full, "ssim_droplets": region, "psnr": psnr(test_lin, ref_lin),
            "flip": flip(test_lin, ref_lin)}
