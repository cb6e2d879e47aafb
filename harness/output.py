"""Result files, each written atomically (scenes.atomic)."""
from __future__ import annotations

import io
import json

import numpy as np

from scenes import atomic


def write_json(path, obj):
    atomic.write(path, lambda f: f.write(json.dumps(obj, indent=2, sort_keys=True, default=_plain)
                                    + "\n"), "w")


def write_npy(path, arr):
    atomic.write(path, lambda f: np.save(f, arr))


def png_bytes(srgb: np.ndarray) -> bytes:
    """srgb: (H, W, 3) or (H, W) in [0, 1] -> 8-bit PNG."""
    from PIL import Image
    buf = io.BytesIO()
    Image.fromarray((np.clip(srgb, 0, 1) * 255 + 0.5).astype(np.uint8)).save(buf, format="PNG")
    return buf.getvalue()


def write_png(path, srgb: np.ndarray):
    """srgb: (H, W, 3) in [0, 1]."""
    write_bytes(path, png_bytes(srgb))


def write_bytes(path, data: bytes):
    atomic.write(path, lambda f: f.write(data))


def write_text(path, text: str):
    atomic.write(path, lambda f: f.write(text), "w")


def _plain(o):
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, tuple):
        return list(o)
    raise TypeError(f"not JSON serialisable: {type(o)}")
