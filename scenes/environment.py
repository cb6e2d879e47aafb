"""One procedural sky-and-ground radiance function, baked once to a GL cubemap and to a
lat-long image for the path tracer. Both bakes and their samplers live here, so tests can
show the two return the same radiance in the same directions."""
from __future__ import annotations

import numpy as np

from .model import Environment

CUBE_SIZE = 256          # texels per cubemap face, as the GL backends upload it
LATLONG_SIZE = (1024, 512)


def radiance(env: Environment, dirs: np.ndarray) -> np.ndarray:
    """RGB radiance (..., 3) arriving from unit world directions (..., 3); y is up."""
    d = np.asarray(dirs, np.float64)
    if env.type == "none":
        return np.zeros(d.shape[:-1] + (3,), np.float64)
    y = np.clip(d[..., 1], -1.0, 1.0)
    zen, hor, gnd = (np.asarray(c, np.float64) for c in (env.zenith, env.horizon, env.ground))
    k = (1 - np.exp(-3 * np.clip(y, 0, 1))) / (1 - np.exp(-3.0))
    sky = hor + (zen - hor) * k[..., None]
    # A smooth band around the horizon keeps the function band-limited enough to bake.
    w = np.clip((y + 0.1) / 0.2, 0, 1)
    w = w * w * (3 - 2 * w)
    return env.intensity * (gnd + (sky - gnd) * w[..., None])


# --- cubemap (OpenGL face order +X -X +Y -Y +Z -Z, row 0 = t = 0) -------------------------

def _face_dirs(face: int, sc, tc):
    one = np.ones_like(sc)
    return {0: (one, -tc, -sc), 1: (-one, -tc, sc), 2: (sc, one, tc),
            3: (sc, -one, -tc), 4: (sc, -tc, one), 5: (-sc, -tc, -one)}[face]


def bake_cubemap(env: Environment, size: int = CUBE_SIZE) -> np.ndarray:
    """(6, size, size, 3) float32 radiance at texel centres."""
    c = (np.arange(size) + 0.5) / size * 2 - 1
    sc, tc = np.meshgrid(c, c)            # [row=t, col=s]
    faces = []
    for f in range(6):
        d = np.stack(_face_dirs(f, sc, tc), axis=-1)
        faces.append(radiance(env, d / np.linalg.norm(d, axis=-1, keepdims=True)))
    return np.stack(faces).astype(np.float32)


def _bilinear(img, x, y):
    """Bilinear lookup, texel centres at +0.5, clamped at the borders."""
    h, w = img.shape[:2]
    x = np.clip(x - 0.5, 0, w - 1)
    y = np.clip(y - 0.5, 0, h - 1)
    x0 = np.minimum(np.floor(x).astype(int), w - 2)
    y0 = np.minimum(np.floor(y).astype(int), h - 2)
    fx, fy = (x - x0)[..., None], (y - y0)[..., None]
    a, b = img[y0, x0], img[y0, x0 + 1]
    c, d = img[y0 + 1, x0], img[y0 + 1, x0 + 1]
    return (a * (1 - fx) + b * fx) * (1 - fy) + (c * (1 - fx) + d * fx) * fy


def sample_cubemap(cube: np.ndarray, dirs: np.ndarray) -> np.ndarray:
    """The GL cubemap lookup (major axis, then bilinear within the face) for unit dirs (N,3)."""
    d = np.asarray(dirs, np.float64).reshape(-1, 3)
    ax = np.argmax(np.abs(d), axis=1)
    x, y, z = d[:, 0], d[:, 1], d[:, 2]
    pos = d[np.arange(len(d)), ax] > 0
    face = ax * 2 + (~pos)
    sc = np.select([face == 0, face == 1, face == 2, face == 3, face == 4], [-z, z, x, x, x], -x)
    tc = np.select([face == 0, face == 1, face == 2, face == 3, face == 4], [-y, -y, z, -z, -y], -y)
    ma = np.abs(d[np.arange(len(d)), ax])
    n = cube.shape[1]
    s = (sc / ma + 1) / 2 * n
    t = (tc / ma + 1) / 2 * n
    out = np.empty((len(d), 3))
    for f in range(6):
        m = face == f
        if m.any():
            out[m] = _bilinear(cube[f].astype(np.float64), s[m], t[m])
    return out


# --- lat-long (Mitsuba envmap convention: u = atan2(x, -z) / 2pi, v = acos(y) / pi) --------

def latlong_dirs(width: int, height: int, rows: range | None = None) -> np.ndarray:
    """(rows, width, 3) unit directions of texel centres; all rows unless `rows` is given."""
    u = (np.arange(width) + 0.5) / width
    v = (np.asarray(rows if rows is not None else range(height)) + 0.5) / height
    phi, theta = np.meshgrid(u * 2 * np.pi, v * np.pi)
    st = np.sin(theta)
    return np.stack([np.sin(phi) * st, np.cos(theta), -np.cos(phi) * st], axis=-1)


def bake_latlong(env: Environment, width: int = LATLONG_SIZE[0], height: int = LATLONG_SIZE[1]) -> np.ndarray:
    """(height, width, 3) float32, row 0 = zenith. The sky depends on elevation only (radiance
    reads y alone), so one column is computed and repeated: a 4096-wide bake for a 0.5° sun
    took 1.1 s of every GT render texel by texel (tests/test_environment.py holds the two
    equal)."""
    column = radiance(env, latlong_dirs(1, height)).astype(np.float32)
    return np.ascontiguousarray(np.broadcast_to(column, (height, width, 3)))


def sample_latlong(img: np.ndarray, dirs: np.ndarray) -> np.ndarray:
    d = np.asarray(dirs, np.float64).reshape(-1, 3)
    h, w = img.shape[:2]
    u = (np.arctan2(d[:, 0], -d[:, 2]) / (2 * np.pi)) % 1.0
    v = np.arccos(np.clip(d[:, 1], -1, 1)) / np.pi
    # wrap horizontally: pad one column each side
    padded = np.concatenate([img[:, -1:], img, img[:, :1]], axis=1).astype(np.float64)
    return _bilinear(padded, u * w + 1, v * h)
