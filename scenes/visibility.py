"""Exact CPU visibility against the occluder meshes (float64), for tests and statistics."""
from __future__ import annotations

import numpy as np

from .model import Scene
from .shapes import ray_mesh_t


def occluder_hit_distance(scene: Scene, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For rays from the eye toward each point: (distance to the point, distance to the
    nearest occluder along the ray; inf if none)."""
    eye = np.asarray(scene.camera.position, np.float64)
    v = np.asarray(points, np.float64) - eye
    dist = np.linalg.norm(v, axis=1)
    d = v / dist[:, None]
    hit = np.full(len(d), np.inf)
    for occ in scene.occluders:
        p, _, f = occ.mesh()
        hit = np.minimum(hit, ray_mesh_t(eye, d, p, f))
    return dist, hit


def centre_occluded(scene: Scene) -> np.ndarray:
    """True where the ray from the eye to a droplet's centre meets an occluder first."""
    dist, hit = occluder_hit_distance(scene, scene.droplets.centers)
    return hit < dist


def in_view(scene: Scene) -> np.ndarray:
    """True where a droplet's centre projects inside the image and lies in front of the eye."""
    cam = scene.camera
    p = cam.project(scene.droplets.centers)
    w, h = cam.resolution
    return (p[:, 2] > cam.near) & (p[:, 0] >= 0) & (p[:, 0] < w) & (p[:, 1] >= 0) & (p[:, 1] < h)


def surface_crossing(scene: Scene) -> np.ndarray:
    """True where a droplet's sphere crosses an occluder's surface (the case the paper lets
    pop under culling): some face of the occluder mesh passes within its radius."""
    c = scene.droplets.centers.astype(np.float64)
    r = scene.droplets.radii.astype(np.float64)
    out = np.zeros(len(r), bool)
    for occ in scene.occluders:
        p, _, f = occ.mesh()
        tri = p.astype(np.float64)[f]
        lo, hi = tri.min(axis=(0, 1)), tri.max(axis=(0, 1))
        # only droplets within reach of the mesh's bounding box need the exact test
        near = np.flatnonzero(np.all((c > lo - r[:, None]) & (c < hi + r[:, None]), axis=1))
        for s in range(0, len(near), 4096):
            idx = near[s:s + 4096]
            d = _point_triangle_distance(c[idx], tri)
            out[idx] |= d.min(axis=1) < r[idx]
    return out


def _point_triangle_distance(pts, tri):
    """Distance (N, F) from points to triangles (F, 3, 3), by sampling-free closest points:
    the plane distance inside, else the nearest edge."""
    a, b, cc = tri[:, 0], tri[:, 1], tri[:, 2]
    n = np.cross(b - a, cc - a)
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    rel = pts[:, None, :] - a[None]
    h = np.einsum("nfk,fk->nf", rel, n)
    proj = pts[:, None, :] - h[..., None] * n[None]

    def inside(p):
        def side(u, v):
            return np.einsum("nfk,fk->nf", np.cross(v[None] - u[None], p - u[None]), n)
        return (side(a, b) >= 0) & (side(b, cc) >= 0) & (side(cc, a) >= 0)

    def seg(u, v):
        e = v - u
        t = np.clip(np.einsum("nfk,fk->nf", pts[:, None, :] - u[None], e)
                    / np.einsum("fk,fk->f", e, e), 0, 1)
        q = u[None] + t[..., None] * e[None]
        return np.linalg.norm(pts[:, None, :] - q, axis=-1)

    edge = np.minimum(np.minimum(seg(a, b), seg(b, cc)), seg(cc, a))
    return np.where(inside(proj), np.abs(h), edge)
