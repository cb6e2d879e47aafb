"""What every GL droplet backend shares: the opaque pass, one droplet draw per depth-peeling
layer (Everitt, composited front to back with RGB transmittance), the culling passes, the
resolve. A backend says how a droplet becomes fragments: `stages`, `draw_mode`, `defines`,
`uniforms`; the shading library (shaders/droplet_shading.glsl) is the same for all."""
from __future__ import annotations

import numpy as np

from scenes import Scene
from ..base import Backend, Frame, Option
from . import (OpaqueScene, Timer, camera_uniforms, create_context, device_string,
               egl_device_env, frustum_uniform, program, px_scale, read_rgba, set_uniforms)
from .culling import FORMAT, MODES, Culler, droplet_records


class GLDropletBackend(Backend):
    stages: dict = {}
    draw_mode = "PATCHES"
    common_options = {
        "peel_layers": Option(4, "depth-peeling layers K (stops early when a layer is empty)",
                              int, lo=1, hi=64),
        # the ground truth decides: 'opaque' matched it better (see the README)
        "composite": Option("opaque", "droplet over what lies behind: 'opaque' (refracted "
                            "cubemap, the paper) or 'transmit' (Fresnel transmission x "
                            "absorption of the layers behind)", str,
                            choices=("opaque", "transmit")),
        "refracted_paths": Option("all", "light the point with every real refracted sun path "
                                  "or only the first (the paper)", str,
                                  choices=("all", "first")),
        "culling": Option("none", "culling: none, occlusion (transform feedback against the "
                          "opaque depth), cascade (also before each peel layer), occlusion-hiz "
                          "(max-depth mip pyramid)", str, choices=MODES),
        "small_px": Option(0.0, "cull droplets whose projected radius is below this many "
                           "pixels (0 = off); works with every culling mode", float, lo=0,
                           hi=1000),
        "device": Option(-1, "EGL device index; -1 = the driver's default", int, lo=-1, hi=64),
    }

    def defines(self, settings) -> dict:
        return {}

    def uniforms(self, scene, settings) -> dict:
        return {}

    @classmethod
    def available(cls):
        try:
            ctx = create_context(egl_device_env())
        except Exception as e:  # noqa: BLE001 - any driver failure means "not here"
            return False, f"no OpenGL 4.5 EGL context: {e}"
        try:
            return True, device_string(ctx)
        finally:
            ctx.release()

    # -- set-up ---------------------------------------------------------------------------
    def prepare(self, scene: Scene, settings: dict) -> None:
        self.scene, self.s = scene, settings
        dev = settings["device"] if settings["device"] >= 0 else egl_device_env()
        self.ctx = ctx = create_context(dev)
        self.device = device_string(ctx)
        ss = settings["supersample"]
        w, h = scene.camera.resolution
        self.out_size, self.size = (w, h), (w * ss, h * ss)
        self.opaque = OpaqueScene(ctx, scene, self.size)

        m, sun = scene.material, scene.sun
        defs = {"HAS_ENV": self.opaque.has_env, "HAS_SUN": max(sun.irradiance) > 0,
                "HAS_DIFFUSE": m.diffuse_weight > 0, "HAS_ABSORPTION": max(m.absorption) > 0,
                "COMPOSITE_OPAQUE": settings["composite"] == "opaque",
                "PATHS_FIRST": settings["refracted_paths"] == "first",
                **self.defines(settings)}
        self.defs = defs
        self.progs = [program(ctx, {**defs, "PEEL": False}, **self.stages),
                      program(ctx, {**defs, "PEEL": True}, **self.stages)]
        uni = {**camera_uniforms(scene), "u_px_scale": px_scale(scene),
               "u_frustum": frustum_uniform(scene), "u_ior": m.ior, "u_rough": m.roughness,
               "u_sun_dir": tuple(np.asarray(sun.direction) / np.linalg.norm(sun.direction)),
               "u_sun_E": sun.irradiance, "u_diffuse": m.diffuse_weight,
               "u_chi": m.absorption, "u_env": 0, "u_opaque_depth": 1, "u_prev_depth": 2,
               "u_size": self.size, **self.uniforms(scene, settings)}
        d = scene.droplets
        self.vbo = ctx.buffer(droplet_records(d.centers, d.radii))
        self._vaos = {}
        for p in self.progs:
            set_uniforms(p, uni)
        from scenes.visibility import surface_crossing
        # the case the paper's culling lets pop: counted where culling is on
        culls = settings["culling"] != "none"
        self.crossing = int(surface_crossing(scene).sum()) if scene.occluders and culls else 0
        self.culler = None
        if settings["culling"] != "none" or settings["small_px"] > 0:
            self.culler = Culler(ctx, settings["culling"], settings["small_px"] * ss,
                                 scene.count, self.size,
                                 {**uni, "u_px_scale": px_scale(scene) * ss}, self.opaque.depth)

        def layer():
            c = ctx.texture(self.size, 4, dtype="f4")
            t = ctx.texture(self.size, 4, dtype="f4")
            i = ctx.texture(self.size, 1, dtype="u4")
            z = ctx.depth_texture(self.size)
            z.compare_func = ""
            return ctx.framebuffer([c, t, i], z), c, t, z, i

        self.layers = [layer(), layer()]
        self.accs = []
        for _ in range(2):
            c = ctx.texture(self.size, 4, dtype="f4")
            t = ctx.texture(self.size, 4, dtype="f4")
            self.accs.append((ctx.framebuffer([c, t]), c, t))
        self.compose = program(ctx, None, vertex_shader="fullscreen.vert",
                                  fragment_shader="compose.frag")
        self.compose_vao = ctx.vertex_array(self.compose, [])
        self.resolve = program(ctx, None, vertex_shader="fullscreen.vert",
                                  fragment_shader="resolve.frag")
        self.resolve_vao = ctx.vertex_array(self.resolve, [])
        self.out_tex = ctx.texture(self.out_size, 4, dtype="f4")
        self.out_fbo = ctx.framebuffer([self.out_tex])
        ctx.patch_vertices = 1
        self.batch = self.patch_batch(scene, settings)
        self.split = None
        if self.culler is not None and self.batch < max(scene.count, 1):
            import shaders
            self.split = ctx.compute_shader(shaders.source("split.comp"))
            self.n_cmds = -(-scene.count // self.batch)
            self.split_cmds = ctx.buffer(reserve=20 * self.n_cmds)
            self.split["u_batch"].value = self.batch
            self.split["u_commands"].value = self.n_cmds

    def vao(self, prog, buf=None):
        """Vertex array of a program over the droplets (buf None) or a culled list."""
        key = (id(prog), buf)
        if key not in self._vaos:
            src = self.vbo if buf is None else self.culler.kept[buf]
            self._vaos[key] = self.ctx.vertex_array(prog, [(src, *FORMAT)])
        return self._vaos[key]

    # -- one frame ------------------------------------------------------------------------
    def render(self) -> Frame:
        with self.ctx:                   # current again, whatever context was made since
            return self._render()

    def _render(self) -> Frame:
        import moderngl
        ctx, s = self.ctx, self.s
        n = self.scene.count
        timer = Timer(ctx)
        self.opaque.draw()
        timer.lap("opaque")
        cull = self.culler
        passes = 0
        if cull is not None:
            cull.build_hiz()
            if cull.hiz is not None:
                timer.lap("hiz")
            self.layers[0][0].use()          # transform feedback needs a framebuffer bound
            draw = cull.first_pass(lambda p: self.vao(p))
            passes = 1
            timer.lap("cull_0")
        prims, samples, used = [], [], 0
        acc = 0
        # an opaque droplet hides what is behind it: one layer is the whole image
        layers = 1 if s["composite"] == "opaque" else s["peel_layers"]
        for k in range(layers):
            fbo, col, tra, depth, _ = self.layers[k % 2]
            fbo.use()
            ctx.viewport = (0, 0, *self.size)
            fbo.clear(0, 0, 0, 0, depth=1.0)
            ctx.enable(moderngl.DEPTH_TEST)
            ctx.depth_func = "<"
            if self.opaque.env_tex is not None:
                self.opaque.env_tex.use(0)
            self.opaque.depth.use(1)
            if k > 0:
                self.layers[(k - 1) % 2][3].use(2)
            prog = self.progs[min(k, 1)]
            mode = getattr(moderngl, self.draw_mode)
            if cull is not None and k > 0 and cull.later is not None:
                prev = self.layers[(k - 1) % 2]
                draw = cull.layer_pass(k, lambda p, b: self.vao(p, b), prev[3], prev[4])
                passes += 1
                timer.lap(f"cull_{k}")
                fbo.use()
                ctx.enable(moderngl.DEPTH_TEST)
                self.opaque.depth.use(1)
                self.layers[(k - 1) % 2][3].use(2)
            q = ctx.query(samples=True, primitives=True)
            with q:
                if cull is not None:
                    buf, cmd = draw
                    if self.split is None:
                        self.vao(prog, buf).render_indirect(cmd, mode, count=1)
                    else:
                        cmd.bind_to_storage_buffer(0)
                        self.split_cmds.bind_to_storage_buffer(1)
                        self.split.run((self.n_cmds + 63) // 64)
                        ctx.memory_barrier()
                        self.vao(prog, buf).render_indirect(self.split_cmds, mode,
                                                            count=self.n_cmds)
                else:
                    for first in range(0, n, self.batch):
                        self.vao(prog).render(mode, vertices=min(self.batch, n - first),
                                              first=first)
            ctx.disable(moderngl.DEPTH_TEST)
            prims.append(int(q.primitives))
            samples.append(int(q.samples))
            timer.lap(f"peel_{k}")
            if samples[-1] == 0 and k > 0:
                break
            used = k + 1
            # compose this layer under the accumulated ones
            dst, src = self.accs[(acc + 1) % 2], self.accs[acc % 2]
            dst[0].use()
            src[1].use(3), src[2].use(4), col.use(5), tra.use(6)
            set_uniforms(self.compose, {"u_acc_color": 3, "u_acc_transmit": 4,
                                           "u_layer_color": 5, "u_layer_transmit": 6,
                                           "u_first": int(k == 0)})
            self.compose_vao.render(moderngl.TRIANGLES, vertices=3)
            acc += 1
            timer.lap("composite")
            if samples[-1] == 0:
                break
        final = self.accs[acc % 2]
        self.out_fbo.use()
        ctx.viewport = (0, 0, *self.out_size)
        final[1].use(3), final[2].use(4), self.opaque.color.use(5)
        set_uniforms(self.resolve, {"u_acc_color": 3, "u_acc_transmit": 4,
                                       "u_opaque_color": 5, "u_ss": s["supersample"]})
        self.resolve_vao.render(moderngl.TRIANGLES, vertices=3)
        img, coverage = read_rgba(self.out_fbo, self.out_size)
        timer.lap("resolve")
        counts = {"droplets": n, "primitives": int(sum(prims)),
                  "culling_passes": cull.pass_counts(passes) if cull is not None else [],
                  "surface_crossing": self.crossing, **self.extra_counts(),
                  "primitives_layer0": prims[0] if prims else 0, "layers_used": used,
                  "samples_per_layer": samples, "primitives_per_layer": prims}
        return Frame(img, timer.stages, counts, self.device, coverage=coverage,
                     extra={"defines": sorted(k for k, v in self.defs.items() if v)})

    def patch_batch(self, scene, settings) -> int:
        """Droplets per draw call; unlimited unless a backend's draws must be split."""
        return max(scene.count, 1)

    def extra_counts(self) -> dict:
        return {}

    def close(self) -> None:
        ctx = getattr(self, "ctx", None)
        if ctx is not None:
            ctx.release()
            self.ctx = None
