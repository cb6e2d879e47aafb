"""local_env = trace and sun_shadow = occluders: the occluders' own triangles (the very mesh
the opaque pass and the path tracer draw, scenes/shapes.py) in a bounding-volume hierarchy
that shaders/occluder_trace.glsl walks, so a ray leaving a droplet sees exactly the occluder
it meets (their texture is their radiance: unlit emitters), and a droplet behind an
occluder gets no sun. Uploaded once per prepare as float textures read by texelFetch, which
every stage of every GL 4.5 device can read (vertex-stage storage buffers are optional)."""
from __future__ import annotations

import numpy as np

from scenes import Scene

LEAF = 4              # triangles per leaf at most
WIDTH = 1024          # texels per row of the node and triangle textures
TEX = 256             # occluder texture bake, as the opaque pass and the GT (256, nearest)


def triangles(scene: Scene):
    """All occluder triangles: (T, 3, 3) positions, (T, 3, 2) uvs, (T,) occluder index."""
    ps, uvs, occ = [], [], []
    for i, o in enumerate(scene.occluders):
        p, uv, f = o.mesh()
        ps.append(p[f]), uvs.append(uv[f]), occ.append(np.full(len(f), i))
    if not ps:
        return np.zeros((0, 3, 3)), np.zeros((0, 3, 2)), np.zeros(0, int)
    return (np.concatenate(ps).astype(np.float64), np.concatenate(uvs).astype(np.float64),
            np.concatenate(occ))


def build_bvh(tri: np.ndarray, leaf: int = LEAF):
    """A binary BVH over triangles (T, 3, 3), split at the median centroid along the widest
    axis (balanced, so the shader's stack stays short), built breadth first so a node's two
    children are next to each other. Returns (nodes, order): nodes (M, 8) float64 rows
    (min xyz, first, max xyz, count); count > 0: a leaf of triangles order[first:first +
    count]; count 0: children first and first + 1."""
    cen = tri.mean(axis=1)
    order = np.arange(len(tri))
    ranges = [(0, len(tri))] if len(tri) else []
    nodes = []
    for lo, hi in ranges:                    # (grows while it is walked)
        idx = order[lo:hi]
        pts = tri[idx].reshape(-1, 3)
        bmin, bmax = pts.min(0), pts.max(0)
        if hi - lo <= leaf:
            nodes.append([*bmin, lo, *bmax, hi - lo])
            continue
        c = cen[idx]
        axis = int(np.argmax(c.max(0) - c.min(0)))
        order[lo:hi] = idx[np.argsort(c[:, axis], kind="stable")]
        mid = (lo + hi) // 2
        nodes.append([*bmin, len(ranges), *bmax, 0])
        ranges += [(lo, mid), (mid, hi)]
    return np.asarray(nodes, np.float64).reshape(-1, 8), order


def _texture(ctx, rows: np.ndarray):
    """(K, 4) float rows as a WIDTH-wide RGBA32F texture, row k at texel (k % W, k // W)."""
    k = max(len(rows), 1)
    h = -(-k // WIDTH)
    data = np.zeros((h * WIDTH, 4), np.float32)
    data[:len(rows)] = rows
    tex = ctx.texture((WIDTH, h), 4, data=data.tobytes(), dtype="f4")
    tex.repeat_x = tex.repeat_y = False
    return tex


class OccluderTrace:
    """The occluders' BVH, triangles and textures on the GL device (shaders/occluder_trace.glsl)."""

    def __init__(self, ctx, scene: Scene):
        import moderngl
        tri, uv, occ = triangles(scene)
        nodes, order = build_bvh(tri)
        tri, uv, occ = tri[order], uv[order], occ[order]
        # node: (min, first), (max, count); triangle: (v0, occluder), (e1, 0), (e2, 0),
        # (uv0, uv1), (uv2, 0, 0)
        self.node_tex = _texture(ctx, nodes.reshape(-1, 4))
        z = np.zeros((len(tri), 1))
        rows = np.stack([np.hstack([tri[:, 0], occ[:, None]]),
                         np.hstack([tri[:, 1] - tri[:, 0], z]),
                         np.hstack([tri[:, 2] - tri[:, 0], z]),
                         np.hstack([uv[:, 0], uv[:, 1]]),
                         np.hstack([uv[:, 2], z, z])], axis=1).reshape(-1, 4)
        self.tri_tex = _texture(ctx, rows)
        layers = max(len(scene.occluders), 1)
        img = np.zeros((layers, TEX, TEX, 3), np.float32)
        for i, o in enumerate(scene.occluders):
            img[i] = o.texture.bake(TEX)
        self.tex = ctx.texture_array((TEX, TEX, layers), 3, data=img.tobytes(), dtype="f4")
        self.tex.filter = (moderngl.NEAREST, moderngl.NEAREST)
        self.tex.repeat_x = self.tex.repeat_y = False
        for t in (self.node_tex, self.tri_tex):
            t.filter = (moderngl.NEAREST, moderngl.NEAREST)
        self.uniforms = {"u_occ_nodes_n": len(nodes)}

    def textures(self) -> dict:
        return {"occ_nodes": self.node_tex, "occ_tris": self.tri_tex, "occ_tex": self.tex}
