"""Occluder geometry as triangle meshes (positions, uvs, faces), shared by every backend, so
the GL pass and the path tracer draw the very same triangles; plus a vectorised ray-mesh
intersection for CPU visibility checks. Faces wind counter-clockwise seen from outside."""
from __future__ import annotations

import numpy as np


def _frame(n):
    n = np.asarray(n, np.float64)
    ref = np.array([0.0, 0.0, 1.0]) if abs(n[1]) > 0.9 else np.array([0.0, 1.0, 0.0])
    u = np.cross(ref, n)
    u /= np.linalg.norm(u)
    return u, np.cross(n, u)


def _quad(corner, eu, ev):
    """One quad: corner + s*eu + t*ev, s,t in [0,1]; normal = eu x ev."""
    p = np.array([corner, corner + eu, corner + eu + ev, corner + ev])
    uv = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], np.float64)
    f = np.array([[0, 1, 2], [0, 2, 3]])
    return p, uv, f


def _merge(parts):
    ps, uvs, fs, base = [], [], [], 0
    for p, uv, f in parts:
        ps.append(p), uvs.append(uv), fs.append(f + base)
        base += len(p)
    return (np.concatenate(ps).astype(np.float32), np.concatenate(uvs).astype(np.float32),
            np.concatenate(fs).astype(np.int32))


def plane_mesh(center, normal, size):
    u, v = _frame(normal)
    eu, ev = u * size[0], v * size[1]
    return _merge([_quad(np.asarray(center) - eu / 2 - ev / 2, eu, ev)])


def box_mesh(center, size):
    c, h = np.asarray(center, np.float64), np.asarray(size, np.float64) / 2
    parts = []
    for axis in range(3):
        for sign in (-1.0, 1.0):
            n = np.zeros(3)
            n[axis] = sign
            a, b = (axis + 1) % 3, (axis + 2) % 3
            ea, eb = np.zeros(3), np.zeros(3)
            ea[a], eb[b] = 2 * h[a], 2 * h[b]
            if sign < 0:
                ea, eb = eb, ea           # keep eu x ev pointing outward
            corner = c + n * h[axis] - ea / 2 - eb / 2
            parts.append(_quad(corner, ea, eb))
    return _merge(parts)


def cylinder_mesh(center, axis, radius, length, segments):
    a = np.asarray(axis, np.float64)
    u, v = _frame(a)
    c = np.asarray(center, np.float64)
    k = np.arange(segments + 1)
    phi = 2 * np.pi * k / segments
    ring = np.cos(phi)[:, None] * u + np.sin(phi)[:, None] * v           # (S+1, 3)
    lo, hi = c - a * length / 2, c + a * length / 2
    side_p = np.concatenate([lo + radius * ring, hi + radius * ring])
    side_uv = np.concatenate([np.stack([k / segments, np.zeros_like(phi)], 1),
                              np.stack([k / segments, np.ones_like(phi)], 1)])
    i = np.arange(segments)
    top = i + segments + 1
    # outward normal = (ring_i+1 - ring_i) x axis direction ... wind so it points out
    side_f = np.concatenate([np.stack([i, i + 1, top + 1], 1), np.stack([i, top + 1, top], 1)])
    parts = [(side_p, side_uv, side_f)]
    for end, sgn in ((hi, 1.0), (lo, -1.0)):
        p = np.concatenate([end[None], end + radius * ring[:-1]])
        uv = np.concatenate([[[0.5, 0.5]], 0.5 + 0.5 * np.stack([np.cos(phi[:-1]),
                                                                 np.sin(phi[:-1])], 1)])
        j = np.arange(segments)
        f = np.stack([np.zeros(segments, int), 1 + j, 1 + (j + 1) % segments], 1)
        if sgn < 0:
            f = f[:, [0, 2, 1]]
        parts.append((p, uv, f))
    return _merge(parts)


def ray_mesh_t(origins, dirs, positions, faces, chunk=2048):
    """Nearest hit distance along each ray (Moller-Trumbore, float64, both sides); inf on miss."""
    o = np.atleast_2d(np.asarray(origins, np.float64))
    d = np.atleast_2d(np.asarray(dirs, np.float64))
    n = max(len(o), len(d))
    o = np.broadcast_to(o, (n, 3))
    d = np.broadcast_to(d, (n, 3))
    p = positions.astype(np.float64)
    v0, e1, e2 = p[faces[:, 0]], p[faces[:, 1]] - p[faces[:, 0]], p[faces[:, 2]] - p[faces[:, 0]]
    best = np.full(n, np.inf)
    for s in range(0, n, chunk):
        oo, dd = o[s:s + chunk, None, :], d[s:s + chunk, None, :]
        pv = np.cross(dd, e2)
        det = np.einsum("rfk,fk->rf", pv, e1)
        ok = np.abs(det) > 1e-14
        inv = np.where(ok, 1.0 / np.where(ok, det, 1.0), 0.0)
        tv = oo - v0
        uu = np.einsum("rfk,rfk->rf", tv, pv) * inv
        qv = np.cross(tv, e1)
        vv = np.einsum("rk,rfk->rf", dd[:, 0], qv) * inv
        t = np.einsum("fk,rfk->rf", e2, qv) * inv
        hit = ok & (uu >= 0) & (vv >= 0) & (uu + vv <= 1) & (t > 1e-9)
        best[s:s + chunk] = np.where(hit, t, np.inf).min(axis=1)
    return best
