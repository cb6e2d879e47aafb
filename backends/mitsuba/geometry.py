"""Droplet geometry for the path tracer: one merged mesh of icospheres with analytic normals,
each droplet's subdivision chosen from its projected size."""
from __future__ import annotations

from functools import lru_cache

import numpy as np

from scenes import Scene


@lru_cache(maxsize=None)
def icosphere(level: int):
    """Unit icosphere: vertices (V,3) float64, faces (F,3) int64 (outward winding), and its
    geometric error 1 - (distance of the nearest face plane from the centre)."""
    t = (1 + 5 ** 0.5) / 2
    v = np.array([[-1, t, 0], [1, t, 0], [-1, -t, 0], [1, -t, 0], [0, -1, t], [0, 1, t],
                  [0, -1, -t], [0, 1, -t], [t, 0, -1], [t, 0, 1], [-t, 0, -1], [-t, 0, 1]],
                 np.float64)
    f = np.array([[0, 11, 5], [0, 5, 1], [0, 1, 7], [0, 7, 10], [0, 10, 11], [1, 5, 9],
                  [5, 11, 4], [11, 10, 2], [10, 7, 6], [7, 1, 8], [3, 9, 4], [3, 4, 2],
                  [3, 2, 6], [3, 6, 8], [3, 8, 9], [4, 9, 5], [2, 4, 11], [6, 2, 10],
                  [8, 6, 7], [9, 8, 1]], np.int64)
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    for _ in range(level):
        edges = np.sort(np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]), axis=1)
        uniq, inv = np.unique(edges, axis=0, return_inverse=True)
        mid = v[uniq[:, 0]] + v[uniq[:, 1]]
        mid /= np.linalg.norm(mid, axis=1, keepdims=True)
        m = inv.reshape(3, -1).T + len(v)          # midpoints of edges 01, 12, 20
        v = np.concatenate([v, mid])
        a, b, c = f[:, 0], f[:, 1], f[:, 2]
        ab, bc, ca = m[:, 0], m[:, 1], m[:, 2]
        f = np.concatenate([np.stack([a, ab, ca], 1), np.stack([b, bc, ab], 1),
                            np.stack([c, ca, bc], 1), np.stack([ab, bc, ca], 1)])
    p = v[f]
    n = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    err = 1.0 - np.abs(np.einsum("fk,fk->f", n, p[:, 0])).min()
    return v, f, float(err)


def mean_scale(level: int) -> float:
    """Icosphere vertices go out to R / (1 - e/2): the faceted silhouette then lies within
    +-e/2 of the sphere's instead of -e..0, so the droplet's area is not biased low and a
    level is good for twice the size."""
    return 1.0 / (1.0 - 0.5 * icosphere(level)[2])


def droplet_levels(scene: Scene, tol_px: float, max_level: int = 6) -> np.ndarray:
    """Subdivision per droplet so its silhouette deviates < tol_px from the sphere's."""
    cam = scene.camera
    c = cam.to_view(scene.droplets.centers)
    z = -c[:, 2]
    d = np.linalg.norm(c, axis=1)
    d_eff = np.maximum(np.where(z > 0, z * z / d, 0.0), 1e-6)
    r_px = scene.droplets.radii.astype(np.float64) * cam.px_scale / d_eff
    errs = np.array([0.5 * icosphere(k)[2] for k in range(max_level + 1)])
    ok = r_px[:, None] * errs[None, :] <= tol_px
    return np.where(ok.any(axis=1), ok.argmax(axis=1), max_level)


def level_groups(levels: np.ndarray) -> list:
    """(level, droplet indices) in the order the merged mesh lays droplets out, level by level
    (droplet_mesh; sun_nee.droplet_lookups reads a face's droplet back from it)."""
    return [(int(lv), np.flatnonzero(levels == lv)) for lv in np.unique(levels)]


def droplet_mesh(scene: Scene, tol_px: float):
    """One merged mesh: positions, analytic normals (float32), faces (uint32), level counts."""
    levels = droplet_levels(scene, tol_px)
    C = scene.droplets.centers.astype(np.float32)
    R = scene.droplets.radii.astype(np.float32)
    pos, nrm, fac, base, hist = [], [], [], 0, {}
    for lv, idx in level_groups(levels):
        vt, ft, _ = icosphere(lv)
        vt32 = vt.astype(np.float32)
        p = C[idx, None, :] + (R[idx] * np.float32(mean_scale(lv)))[:, None, None] * vt32
        pos.append(p.reshape(-1, 3))
        nrm.append(np.broadcast_to(vt32, p.shape).reshape(-1, 3))
        offs = base + np.arange(len(idx), dtype=np.int64)[:, None, None] * len(vt)
        fac.append((ft[None] + offs).reshape(-1, 3))
        base += len(idx) * len(vt)
        hist[lv] = int(len(idx))
    if not pos:
        return None
    return (np.concatenate(pos), np.concatenate(nrm), np.concatenate(fac).astype(np.uint32),
            hist)
