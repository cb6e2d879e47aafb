"""numpy -> Dr.Jit arrays at a fixed alignment. Dr.Jit reads a numpy array's memory where it
is and compiles that address's alignment into every kernel that loads it, so where malloc
happened to put an array decided whether the next process found the kernel in Dr.Jit's cache
(a GT frame's kernel takes 1-3 s to compile on 2 cores)."""
from __future__ import annotations

import numpy as np

ALIGN = 64               # bytes: a cache line, and more than any SIMD load asks for


def aligned(a, dtype=np.float32) -> np.ndarray:
    """A contiguous copy of `a` as `dtype`, starting at a multiple of ALIGN bytes."""
    a = np.asarray(a, dtype)
    buf = np.empty(a.nbytes + ALIGN, np.uint8)
    off = -buf.ctypes.data % ALIGN
    out = buf[off:off + a.nbytes].view(dtype).reshape(a.shape)
    out[...] = a
    return out


def flat(kind, a, dtype=np.float32):
    """A 1-D Dr.Jit array of type `kind` (mi.Float, mi.UInt32, ...) from `a`, raveled."""
    return kind(aligned(np.ravel(a), dtype))


def columns(kind, a, dtype=np.float32):
    """A Dr.Jit vector (mi.Point3f, mi.Vector3f, ...) from the columns of an (n, k) array."""
    a = np.asarray(a)
    return kind(*(aligned(a[:, j], dtype) for j in range(a.shape[1])))
