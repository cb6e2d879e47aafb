"""The level of detail's tables kept across prepares in this process. A table depends only on
its shader's source, the uniforms it is given, the textures it reads (the environment, other
tables) and the device, not on where the droplets are, so a later prepare with the same
material, sun and environment (a sweep's next point, a repeated run, the test suite) uploads
the baked numbers instead of compiling and baking again."""
from __future__ import annotations

import hashlib
from collections import OrderedDict

import numpy as np

LIMIT = 256                      # tables kept (each a few kB)
_TABLES: OrderedDict[str, tuple] = OrderedDict()


def key(*parts) -> str:
    """A digest of everything a bake's result depends on (reprs of str, numbers, tuples)."""
    return hashlib.sha256(repr(parts).encode()).hexdigest()


def lookup(k: str) -> tuple | None:
    v = _TABLES.get(k)
    if v is not None:
        _TABLES.move_to_end(k)
    return v


def store(k: str, arrays: tuple) -> None:
    _TABLES[k] = arrays
    while len(_TABLES) > LIMIT:
        _TABLES.popitem(last=False)


def upload(ctx, shape, array: np.ndarray):
    """One RGBA32F 2D table texture (edge-clamped) from a baked array."""
    tex = ctx.texture(shape, 4, data=np.ascontiguousarray(array, np.float32).tobytes(),
                      dtype="f4")
    tex.repeat_x = tex.repeat_y = False
    return tex


def clear() -> None:
    _TABLES.clear()
