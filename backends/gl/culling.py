"""Droplet culling for the GL backends (paper 2.3): passes that keep a droplet only if it can
still show (shaders/cull_test.glsl), writing the kept ones to a buffer in the input's format
and counting them into an indirect draw command, so the draw that follows needs no CPU round
trip. A pass is transform feedback through a geometry shader (shaders/cull.geom, the paper)
or a compute shader appending with an atomic counter (shaders/cull.comp). Modes: occlusion
(against the opaque depth), occlusion-hiz (against a max-depth mip pyramid), cascade
(occlusion, then before each depth-peeling layer against the previous layer); small_px culls
by projected size first."""
from __future__ import annotations

import math

import numpy as np

from . import UNIT, bind, compute, program, set_uniforms

MODES = ("none", "occlusion", "cascade", "occlusion-hiz")
STAGES = ("feedback", "compute")
CMD_RESET = np.array([0, 1, 0, 0], np.uint32).tobytes()   # count, instances, first, base
FORMAT = ("4f 1u", "in_droplet", "in_id")                  # centre, radius; droplet index
STRIDE = 20


def droplet_records(centers, radii, ids=None) -> bytes:
    """The droplet attribute format every pass reads and the culling passes write; ids are
    the droplets' indices in the scene (default 0..n-1)."""
    rec = np.zeros(len(radii), dtype=[("c", "<f4", 3), ("r", "<f4"), ("id", "<u4")])
    rec["c"], rec["r"] = centers, radii
    rec["id"] = np.arange(len(radii)) if ids is None else ids
    return rec.tobytes() if len(rec) else b"\0" * STRIDE


class Culler:
    def __init__(self, ctx, mode, small_px, n, size, uniforms, opaque_depth, hiz=None,
                 layer_defines=None, stage="feedback", source=None):
        """hiz: another culler's max-depth pyramid of the same opaque depth, to share;
        layer_defines: how the droplet layers were drawn (COMPOSITE_OPAQUE, ADAPTIVE_PEEL),
        for the cascade's reads of them; stage: transform 'feedback' or 'compute' (which
        reads the n droplet records from `source`)."""
        self.ctx, self.mode, self.n, self.size = ctx, mode, n, size
        self.stage, self.source = stage, source
        self.last_pass = 0                      # the last pass run (kept_ids' check)
        self.opaque_depth = opaque_depth
        occl = mode in ("occlusion", "cascade", "occlusion-hiz")
        first_defs = {"OCCLUSION": occl, "HIZ": mode == "occlusion-hiz",
                      "SMALL_PX": small_px > 0}
        stages = dict(vertex_shader="droplet_tess.vert", geometry_shader="cull.geom")
        uni = {**uniforms, "u_size": tuple(size), "u_small_px": float(small_px),
               "u_hiz_levels": 1 + int(math.floor(math.log2(max(size)))),
               "u_inv_proj": np.linalg.inv(uniforms["u_proj"])}
        varyings = ["o_droplet", "o_id"]

        def make(defs):
            if stage == "compute":
                return compute(ctx, "cull.comp", defs)
            return program(ctx, defs, varyings=varyings, **stages)
        self.first = make(first_defs)
        self.later = None
        if mode == "cascade":
            self.later = make({"CASCADE": True, **(layer_defines or {})})
        if stage == "compute":
            uni["u_n"] = n
        if self.later is None:
            uni.pop("u_peel_tau", None)         # adaptive peeling changes only the cascade
        set_uniforms([p for p in (self.first, self.later) if p is not None], uni)
        cap = max(n, 1) * STRIDE
        self.kept = [ctx.buffer(reserve=cap), ctx.buffer(reserve=cap)]
        self.cmds = []
        self.hiz, self.owns_hiz = hiz, False
        if mode == "occlusion-hiz" and hiz is None:
            import moderngl
            self.owns_hiz = True
            self.hiz = ctx.texture(size, 1, dtype="f4")
            self.hiz.build_mipmaps()
            self.hiz.filter = (moderngl.NEAREST_MIPMAP_NEAREST, moderngl.NEAREST)
            self.levels = uni["u_hiz_levels"]
            self.hiz_prog = compute(ctx, "hiz.comp")

    def hiz_source(self):
        """The max-depth pyramid this culler builds (None without one), for sharing."""
        return self.hiz if self.owns_hiz else None

    def _cmd(self, k):
        while len(self.cmds) <= k:
            self.cmds.append(self.ctx.buffer(reserve=16))
        return self.cmds[k]

    def build_hiz(self) -> bool:
        """Build the max-depth pyramid if this culler owns it; True when it did."""
        if not self.owns_hiz:
            return False
        ctx = self.ctx
        w, h = self.size
        bind({"opaque_depth": self.opaque_depth})
        self.hiz_prog["u_depth"].value = UNIT["opaque_depth"]
        for lv in range(self.levels):
            lw, lh = max(1, w >> lv), max(1, h >> lv)
            self.hiz_prog["u_from_depth"].value = int(lv == 0)
            self.hiz.bind_to_image(0, read=True, write=False, level=max(lv - 1, 0))
            self.hiz.bind_to_image(1, read=False, write=True, level=lv)
            self.hiz_prog.run((lw + 7) // 8, (lh + 7) // 8, 1)
            ctx.memory_barrier()
        return True

    def first_pass(self, vao_all):
        """All droplets -> kept[0]; returns (buffer, command) for the layer-0 draw."""
        cmd = self._cmd(0)
        cmd.write(CMD_RESET)
        cmd.bind_to_storage_buffer(0)
        cmd.bind_to_storage_buffer(1)
        bind({"opaque_depth": self.opaque_depth})
        if self.hiz is not None:
            bind({"hiz": self.hiz})
        self.first["u_limit_by_input"].value = 0
        self._run(self.first, vao_all, self.source, self.kept[0])
        self.last_pass = 0
        return 0, cmd

    def layer_pass(self, k, vao_kept, prev_depth, prev_id):
        """Before peel layer k >= 1: the cascade re-culls the previous list; the other modes
        draw the first pass's list again."""
        if self.later is None:
            return 0, self.cmds[0]
        src, dst = (k - 1) % 2, k % 2
        cmd = self._cmd(k)
        cmd.write(CMD_RESET)
        cmd.bind_to_storage_buffer(0)
        self.cmds[k - 1].bind_to_storage_buffer(1)
        bind({"prev_depth": prev_depth, "prev_id": prev_id})
        self.later["u_limit_by_input"].value = 1
        self._run(self.later, lambda p: vao_kept(p, src), self.kept[src], self.kept[dst])
        self.last_pass = k
        return dst, cmd

    def _run(self, prog, vao, src, dst):
        """One pass over n input records: transform feedback through vao(prog), or the
        compute shader reading src."""
        if self.stage == "compute":
            src.bind_to_storage_buffer(2)
            dst.bind_to_storage_buffer(3)
            groups = max(1, -(-self.n // 256))     # cull.comp's GROUP
            gx = min(groups, 65535)                # the guaranteed work-group count per axis
            prog.run(gx, -(-groups // gx), 1)
        else:
            vao(prog).transform(dst, vertices=self.n)
        self.ctx.memory_barrier()

    def kept_ids(self, k: int) -> np.ndarray:
        """Indices of the droplets pass k kept (for tests; reads the GPU buffers). The
        cascade's lists ping-pong between two buffers: only the last two passes' remain."""
        if self.later is not None and k < self.last_pass - 1:
            raise ValueError(f"pass {k}'s list was overwritten by pass {k + 2}")
        with self.ctx:
            return self._kept_ids(k)

    def _kept_ids(self, k: int) -> np.ndarray:
        n = int(np.frombuffer(self.cmds[k].read(4), np.uint32)[0])
        buf = self.kept[0 if self.later is None else k % 2]
        rec = np.frombuffer(buf.read(n * STRIDE), np.uint32).reshape(n, 5) if n else \
            np.zeros((0, 5), np.uint32)
        return np.sort(rec[:, 4])

    def pass_counts(self, passes: int) -> list[dict]:
        """Kept / culled per pass (read after the frame, outside the timed stages)."""
        out, prev = [], self.n
        for k in range(passes):
            kept = int(np.frombuffer(self.cmds[k].read(4), np.uint32)[0])
            out.append({"name": "first" if k == 0 else f"layer_{k}", "input": prev,
                        "kept": kept, "culled": prev - kept})
            prev = kept
        return out
