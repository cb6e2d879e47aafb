"""The one display transform every image is compared and shown through: a fixed exposure,
clamp, and the sRGB curve. Below both the backends (a peer bakes its textures with it) and the
harness (metrics, report), so neither imports the other for it."""
from __future__ import annotations

import numpy as np

EXPOSURE = 1.0


def tonemap(linear: np.ndarray, exposure: float = EXPOSURE) -> np.ndarray:
    """Linear RGB -> sRGB-encoded [0, 1] (the IEC 61966-2-1 curve)."""
    x = np.clip(np.nan_to_num(np.asarray(linear, np.float64) * exposure, nan=0.0), 0.0, 1.0)
    return np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1 / 2.4) - 0.055)
