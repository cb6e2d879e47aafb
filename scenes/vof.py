"""Droplets from a VoF field on a locally refined grid of boxes (paper, section 2): a cell
holds a droplet where its VoF exceeds a threshold while every face neighbour's is below it;
the droplet sits at the cell centre with volume VoF * cell volume. Resolved liquid (cells
whose neighbours are liquid too) is not a droplet.

The grid has two levels: coarse cells, some split into 2x2x2 fine cells. It is stored as a
fine-resolution array `leaf` mapping each fine voxel to the id of the leaf cell holding it, so
face adjacency across levels is just "two neighbouring voxels belong to different leaves"."""
from __future__ import annotations

import numpy as np


class LeafGrid:
    def __init__(self, origin, coarse_size: float, refined: np.ndarray):
        """refined: bool (nx, ny, nz) over coarse cells, True where split into 2x2x2."""
        self.origin = np.asarray(origin, np.float64)
        self.h = float(coarse_size)
        refined = np.asarray(refined, bool)
        nx, ny, nz = refined.shape
        fine_ref = np.repeat(np.repeat(np.repeat(refined, 2, 0), 2, 1), 2, 2)
        fi, fj, fk = np.indices((2 * nx, 2 * ny, 2 * nz), dtype=np.int64)
        # coarse leaves get the id of their coarse index, fine leaves an id after all coarse ones
        coarse_id = (fi // 2 * ny + fj // 2) * nz + fk // 2
        fine_id = nx * ny * nz + (fi * 2 * ny + fj) * 2 * nz + fk
        raw = np.where(fine_ref, fine_id, coarse_id)
        ids, leaf = np.unique(raw, return_inverse=True)
        self.leaf = leaf.reshape(raw.shape).astype(np.int32)
        self.n_leaves = len(ids)
        is_fine = ids >= nx * ny * nz
        size = np.where(is_fine, self.h / 2, self.h)
        # leaf centres: mean of its fine-voxel centres
        cnt = np.bincount(self.leaf.ravel(), minlength=self.n_leaves)
        cen = np.stack([np.bincount(self.leaf.ravel(), (a.ravel() + 0.5) * self.h / 2,
                                    self.n_leaves) / cnt for a in (fi, fj, fk)], axis=1)
        self.centers = self.origin + cen
        self.sizes = size
        self.volumes = size ** 3

    def neighbour_max(self, values: np.ndarray) -> np.ndarray:
        """Per leaf, the largest value among its face neighbours (-inf if none)."""
        out = np.full(self.n_leaves, -np.inf)
        lf = self.leaf
        for ax in range(3):
            a = np.moveaxis(lf, ax, 0)
            lo, hi = a[:-1].ravel(), a[1:].ravel()
            m = lo != hi
            lo, hi = lo[m], hi[m]
            np.maximum.at(out, lo, values[hi])
            np.maximum.at(out, hi, values[lo])
        return out


def droplet_cells(vof, neighbour_max, centers, volumes, threshold: float = 0.05):
    """The rule: a cell over the threshold whose every face neighbour is below it is a droplet
    at the cell centre with volume VoF x cell volume. Returns centres (M,3), radii (M,)."""
    keep = (vof > threshold) & (neighbour_max < threshold)
    return centers[keep], np.cbrt(3 * vof[keep] * volumes[keep] / (4 * np.pi))


def droplets_from_vof(grid: LeafGrid, vof: np.ndarray, threshold: float = 0.05):
    """Centres (M,3) and radii (M,) of the droplet cells of a leaf-wise VoF field."""
    vof = np.asarray(vof, np.float64)
    return droplet_cells(vof, grid.neighbour_max(vof), grid.centers, grid.volumes, threshold)


def droplets_on_grid(vof: np.ndarray, edges, threshold: float = 0.05):
    """The rule on a structured grid (a VTK image or rectilinear grid): vof[i, j, k] per cell,
    edges = the cell boundaries along x, y, z (lengths nx+1, ny+1, nz+1)."""
    vof = np.asarray(vof, np.float64)
    nb = np.full(vof.shape, -np.inf)
    for ax in range(3):                       # the larger face neighbour along each axis
        a, m = np.moveaxis(vof, ax, 0), np.moveaxis(nb, ax, 0)
        m[:-1] = np.maximum(m[:-1], a[1:])
        m[1:] = np.maximum(m[1:], a[:-1])
    mids = [0.5 * (e[1:] + e[:-1]) for e in edges]
    sizes = [np.diff(e) for e in edges]
    cx, cy, cz = np.meshgrid(*mids, indexing="ij")
    vol = np.einsum("i,j,k->ijk", *sizes)
    centers = np.stack([cx, cy, cz], axis=-1).reshape(-1, 3)
    return droplet_cells(vof.ravel(), nb.ravel(), centers, vol.ravel(), threshold)


def synthetic_field(count: int, rng: np.random.Generator, threshold: float = 0.05):
    """A pool of resolved liquid (its interface band refined) plus `count` sub-cell droplets
    planted in isolated cells, coarse and fine. Returns (grid, vof)."""
    # droplet cells use one parity class, so two planted cells never share a face
    n = max(8, int(np.ceil((3.2 * count) ** (1 / 3))) + 4)
    nx, ny, nz = n, n, n
    h = 2.0 / n
    origin = np.array([-1.0, 0.0, -1.0])
    ci, cj, ck = np.indices((nx, ny, nz))
    xc = origin[0] + (ci + 0.5) * h
    zc = origin[2] + (ck + 0.5) * h
    surface = 0.18 + 0.04 * np.sin(3 * xc) * np.cos(2 * zc)       # pool height
    y_lo, y_hi = cj * h, (cj + 1) * h
    refined = (y_lo < surface + h) & (y_hi > surface - h)           # the interface band
    grid = LeafGrid(origin, h, refined)

    c, s = grid.centers, grid.sizes
    surf = 0.18 + 0.04 * np.sin(3 * c[:, 0]) * np.cos(2 * c[:, 2])
    vof = np.clip((surf - (c[:, 1] - s / 2)) / s, 0.0, 1.0)         # liquid below the surface

    # candidates: empty leaves away from liquid, one parity class of their own level
    idx = np.floor((c - origin) / s[:, None]).astype(np.int64)
    parity = idx.sum(axis=1) % 2 == 0
    empty_nb = grid.neighbour_max(vof) <= 0.0
    # neighbours all on the cell's own level, so picks on different levels never touch
    same_level = (grid.neighbour_max(s) == s) & (-grid.neighbour_max(-s) == s)
    cand = np.flatnonzero((vof == 0) & empty_nb & parity & same_level)
    pick = rng.choice(cand, size=min(count, len(cand)), replace=False)
    vof[pick] = rng.uniform(2 * threshold, 0.5, size=len(pick))
    return grid, vof
