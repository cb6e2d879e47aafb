"""Reading a user's image: linear .npy or .exr (H x W x 3), or an sRGB .png decoded to linear."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from scenes import InputError


def read_linear(path, field="image") -> np.ndarray:
    path = Path(path)
    if not path.is_file():
        raise InputError(field, f"no such file: {path}")
    try:
        if path.suffix == ".npy":
            img = np.load(path, allow_pickle=False)
        elif path.suffix == ".exr":
            import OpenEXR
            with OpenEXR.File(str(path)) as f:
                ch = f.channels()
                if "RGB" in ch:
                    img = ch["RGB"].pixels
                elif all(c in ch for c in "RGB"):
                    img = np.stack([ch[c].pixels for c in "RGB"], -1)
                else:
                    raise InputError(field, f"{path} has no R, G, B channels (it has: "
                                     f"{', '.join(ch)})")
        elif path.suffix == ".png":
            from PIL import Image
            s = np.asarray(Image.open(path).convert("RGB"), np.float64) / 255
            img = np.where(s <= 0.04045, s / 12.92, ((s + 0.055) / 1.055) ** 2.4)
        else:
            raise InputError(field, f"{path}: expected a linear .npy or .exr, or an sRGB .png")
    except (ValueError, OSError, RuntimeError) as e:
        raise InputError(field, f"{path} is not a readable image ({e})") from None
    img = np.asarray(img)
    if img.ndim != 3 or img.shape[2] < 3 or not np.issubdtype(img.dtype, np.number) \
            or np.iscomplexobj(img):
        raise InputError(field, f"{path}: expected real H x W x 3, got {img.dtype} "
                         f"{img.shape}")
    img = img[..., :3].astype(np.float64)
    if not np.isfinite(img).all():
        raise InputError(field, f"{path} has non-finite pixels")
    return img
