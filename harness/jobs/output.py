"""Result files, each written atomically (scenes.atomic)."""
from __future__ import annotations

import io
import json
import math
from pathlib import Path, PurePath

import numpy as np

from scenes import atomic


def write_json(path, obj) -> str:
    text = dumps(obj, indent=2, sort_keys=True) + "\n"
    atomic.write(path, lambda f: f.write(text), "w")
    return text


def write_record(path, obj) -> dict:
    """write_json, returning what a later reader of the file gets (keys sorted, NaN null): the
    report and results.csv are made from that, so a rebuilt report is the same page."""
    return json.loads(write_json(path, obj))


def dumps(obj, **kw) -> str:
    """Strict JSON: NaN and Infinity (PSNR of identical images is inf) become null, numpy
    scalars and arrays plain numbers and lists."""
    return json.dumps(strict(obj), default=_plain, allow_nan=False, **kw)


def strict(o):
    if isinstance(o, (float, np.floating)) and not math.isfinite(o):
        return None
    if isinstance(o, dict):
        return {k: strict(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [strict(v) for v in o]
    if isinstance(o, np.ndarray):
        return strict(o.tolist())
    return o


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
    if isinstance(o, PurePath):
        return str(o)
    raise TypeError(f"not JSON serialisable: {type(o)}")


def write_exr(path, img) -> None:
    """Linear float32 RGB as OpenEXR (ZIP), atomically."""
    import OpenEXR
    data = np.ascontiguousarray(img[..., :3], np.float32)
    header = {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage}
    tmp = Path(path).with_name(f".{Path(path).name}.tmp.exr")
    try:
        with OpenEXR.File(header, {"RGB": data}) as f:
            f.write(str(tmp))
        write_bytes(path, tmp.read_bytes())
    finally:
        tmp.unlink(missing_ok=True)
