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
