"""depth_order = abuffer: per-pixel lists of droplet fragments (shaders/abuffer.glsl), composed
nearest first in shaders/abuffer_resolve.frag, so that one droplet pass shows every droplet a
pixel sees instead of one depth-peeling pass per layer.

The node store starts at NODES_PER_PIXEL per sample pixel and grows to what a frame counted
(the frame is then drawn again), up to the device's largest storage block; what still does
not fit is dropped, and counted in the frame's counts (`abuffer_dropped`), as are the nodes
beyond a pixel's nearest DEPTH that the resolve leaves out while the pixel could still show
them (`abuffer_beyond_depth`)."""
from __future__ import annotations

import numpy as np

NODES_PER_PIXEL = 4
DEPTH = 32                               # nodes a pixel composes, nearest first
MAX_NODES = 2**31                        # and the device's largest storage block
HEADS, NODES, COUNT = 4, 5, 6            # storage bindings (abuffer.glsl)


class ABuffer:
    def __init__(self, ctx, size, opaque: bool):
        self.ctx, self.size = ctx, size
        self.node_bytes = 16 * (2 if opaque else 3)
        self.max_nodes = min(int(ctx.info["GL_MAX_SHADER_STORAGE_BLOCK_SIZE"]) // self.node_bytes,
                             MAX_NODES)
        self.heads = ctx.buffer(reserve=4 * size[0] * size[1])
        self.heads.clear()                   # the resolve clears each head it reads after
        self.count = ctx.buffer(reserve=8)
        self.nodes = None
        self._reserve(max(int(NODES_PER_PIXEL * size[0] * size[1]), 1))

    def _reserve(self, n: int):
        self.capacity = min(n, self.max_nodes)
        if self.nodes is not None:
            self.nodes.release()
        self.nodes = self.ctx.buffer(reserve=self.capacity * self.node_bytes)

    def begin(self, progs):
        """Before the droplet pass: an empty node count, the buffers bound, the capacity
        known to the droplet programs."""
        self.count.write(np.zeros(2, np.uint32).tobytes())
        self.heads.bind_to_storage_buffer(HEADS)
        self.nodes.bind_to_storage_buffer(NODES)
        self.count.bind_to_storage_buffer(COUNT)
        for prog in progs:
            if "u_abuf_capacity" in prog:
                prog["u_abuf_capacity"].value = self.capacity

    def counts(self) -> dict:
        """The last frame's fragments, those the store had no room for, and those beyond
        the nearest ABUF_DEPTH of their pixel (left out by the resolve)."""
        n, deep = (int(v) for v in np.frombuffer(self.count.read(), np.uint32))
        return {"abuffer_fragments": n, "abuffer_dropped": max(n - self.capacity, 0),
                "abuffer_beyond_depth": deep}

    def grow(self, n: int) -> bool:
        """After a pass that counted n fragments, more than fit: room for them (and a quarter
        more); False when they fit or the store is already as large as the device allows."""
        if n <= self.capacity or self.capacity >= self.max_nodes:
            return False
        self._reserve(n + n // 4)
        return True

    def uniforms(self) -> dict:
        return {"u_abuf_width": self.size[0]}
