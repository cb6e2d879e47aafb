"""The level of detail's tables kept across prepares in this process. A table depends only on
its shader's source, the uniforms it is given, the textures it reads (the environment, other
tables) and the device, not on where the droplets are, so a later prepare with the same
material, sun and environment (a sweep's next point, a repeated run, the test suite) uploads
the baked numbers instead of compiling and baking again."""
from __future__ import annotations

import hashlib
from collections import OrderedDict

import numpy as np

import shaders
from . import compute, device_string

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


def bake(ctx, shader: str, defs: dict, values: dict, shape, outputs: int, key_extra=()):
    """(key, textures): `outputs` RGBA32F tables of `shape` that compute shader `shader` writes
    to image units 0, 1, ... (one invocation group per texel), baked with uniforms `values`, or
    uploaded from this cache where the same bake ran before. key_extra: what else the result
    depends on (the textures the shader reads)."""
    k = key(shader, shaders.source(shader, defs), sorted(values.items()), shape, *key_extra,
            device_string(ctx))
    cached = lookup(k)
    if cached is not None:
        return k, [upload(ctx, shape, a) for a in cached]
    prog = compute(ctx, shader, defs)
    for name, v in values.items():
        if prog.get(name, None) is not None:     # optimised out when the scene lacks it
            prog[name].value = v
    textures = [ctx.texture(shape, 4, dtype="f4") for _ in range(outputs)]
    for unit, t in enumerate(textures):
        t.repeat_x = t.repeat_y = False
        t.bind_to_image(unit, read=False, write=True)
    prog.run(*shape)
    ctx.memory_barrier()
    store(k, tuple(np.frombuffer(t.read(), np.float32).copy() for t in textures))
    return k, textures
