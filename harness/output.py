"""Atomic result writing (temp file in the same folder + rename), so an interrupted run
never leaves a half-written file where a finished one was."""
from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path

import numpy as np


def _umask() -> int:
    old = os.umask(0o022)
    os.umask(old)
    return old


FILE_MODE = 0o666 & ~_umask()     # what open() would give; mkstemp's 0600 hid results from others


def _atomic(path: Path, write, mode="wb"):
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    try:
        os.fchmod(fd, FILE_MODE)
        with os.fdopen(fd, mode) as f:
            write(f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def write_json(path, obj):
    _atomic(path, lambda f: f.write(json.dumps(obj, indent=2, sort_keys=True, default=_plain)
                                    + "\n"), "w")


def write_npy(path, arr):
    _atomic(path, lambda f: np.save(f, arr))


def write_png(path, srgb: np.ndarray):
    """srgb: (H, W, 3) in [0, 1]."""
    from PIL import Image
    img = Image.fromarray((np.clip(srgb, 0, 1) * 255 + 0.5).astype(np.uint8))
    _atomic(path, lambda f: img.save(f, format="PNG"))


def write_bytes(path, data: bytes):
    _atomic(path, lambda f: f.write(data))


def write_text(path, text: str):
    _atomic(path, lambda f: f.write(text), "w")


def _plain(o):
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, tuple):
        return list(o)
    raise TypeError(f"not JSON serialisable: {type(o)}")
