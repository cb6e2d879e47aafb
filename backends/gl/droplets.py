"""What every GL droplet backend shares: the opaque pass, one droplet draw per depth-peeling
layer (Everitt, composited front to back with RGB transmittance), the culling passes, the
resolve. A backend says how a droplet becomes fragments: `stages`, `draw_mode`, `defines`,
`uniforms`; the shading library (shaders/droplet_shading.glsl) is the same for all.

The droplets are drawn in groups (`DropletGroup`): each has its own buffer, programs and culler,
because a dynamic branch between two shading models costs both on a SIMD rasteriser such as
llvmpipe (measured: an untaken branch to the full model cost 2.3 s of a 3.2 s 10^6 frame), so a
droplet is given the program it needs before the frame, from its projected size.

A frame runs the stages in order: opaque (-> probe) -> cull -> (draw layer k -> compose
layer k-1)* -> resolve (which composes the last layer)."""
from __future__ import annotations

import math
import os
import time
from dataclasses import dataclass, field

import numpy as np

from scenes import Scene
from ..base import Backend, Frame, Option
from . import (OpaqueScene, Timer, bind, camera_uniforms, compute, create_context,
               device_string, egl_device_env, frustum_uniform, inv_view_proj, program,
               read_rgba, set_uniforms)
from . import abuffer as abuffer_lib
from .abuffer import ABuffer
from .culling import FORMAT, MODES, STAGES, Culler, droplet_records
from .env_table import SYMMETRIC, EnvTable
from .lod import projected_radius_px
from .medium import Medium
from .occluder_trace import OccluderTrace
from .probe import Probe
from .sun_table import SunTable


@dataclass
class Layer:
    """One depth-peeling layer's render target."""
    fbo: object
    color: object           # RGBA: radiance, alpha = droplet coverage
    transmit: object        # RGB transmittance through the droplet
    depth: object           # peeled against by the next layer
    ids: object             # droplet index per texel (the cascade's previous-layer test)


@dataclass
class Accum:
    """Front-to-back accumulation of the composed layers."""
    fbo: object
    color: object
    transmit: object        # alpha: coverage so far


@dataclass
class GroupSpec:
    """What a backend asks for: the droplets (indices) one program pair draws."""
    name: str
    ids: np.ndarray
    stages: dict
    draw_mode: str
    defines: dict
    uniforms: dict = field(default_factory=dict)     # for this group's programs only


@dataclass
class DropletGroup:
    """One group as set up: its records, the layer-0 and peeling programs, culler, batches."""
    name: str
    ids: np.ndarray
    draw_mode: str
    vbo: object
    progs: list
    culler: object = None
    batch: int = 1
    split: object = None
    n_cmds: int = 0
    split_cmds: object = None


def planted_slowdown() -> float:
    """DROPBENCH_SEED_REGRESSION=slow:F -> F - 1 (else 0): each frame then sleeps F - 1 times
    its own time — a regression planted on purpose, to measure how often `bench` catches
    one. Read once per prepare, not per frame."""
    spec = os.environ.get("DROPBENCH_SEED_REGRESSION", "")
    return max(float(spec[5:]) - 1.0, 0.0) if spec.startswith("slow:") else 0.0


class GLDropletBackend(Backend):
    stages: dict = {}
    draw_mode = "PATCHES"
    options = {
        "peel_layers": Option(4, "depth-peeling layers K (stops early when a layer is empty)",
                              int, lo=1, hi=64),
        "depth_order": Option("peel", "how a pixel finds the droplets behind its front one "
                              "(partial coverage, transmit): 'peel' (peel_layers depth-peeling "
                              "passes, Everitt) or 'abuffer' (one pass storing every droplet "
                              "fragment in per-pixel lists, sorted and composed in the "
                              "resolve; with coverage = analytic each carries an 8 x 8 "
                              "coverage mask, Carpenter's A-buffer)", str,
                              choices=("peel", "abuffer")),
        # the ground truth decides: 'opaque' matched it better (see the README)
        "composite": Option("opaque", "droplet over what lies behind: 'opaque' (refracted "
                            "cubemap, the paper) or 'transmit' (Fresnel transmission x "
                            "absorption of the layers behind)", str,
                            choices=("opaque", "transmit")),
        "peel_epsilon": Option(0.0, "adaptive peeling: a pixel takes no more layers once its "
                               "transmittance through the layers in front, times the scene's "
                               "brightest background radiance, is below this (0 = peel every "
                               "layer); the cascade then culls droplets only such pixels "
                               "would show", float, lo=0, hi=1e6),
        "refracted_paths": Option("all", "light the point with every real refracted sun path "
                                  "or only the first (the paper)", str,
                                  choices=("all", "first")),
        "env_orders": Option(1, "the environment's light through the droplet by order: p = 0 "
                             "(reflection), 1 (through), then each internal reflection up to "
                             "this p (1: the paper's R + T^2; 3 leaves 0.3 % of a water "
                             "droplet's light out, but with local_env = cubemap it adds to "
                             "droplets already too bright: docs/measurements/"
                             "shading-lod-and-orders-tire-spray-1e4-640x360.md)", int, lo=1,
                             hi=8),
        "culling": Option("none", "culling: none, occlusion (transform feedback against the "
                          "opaque depth), cascade (also before each peel layer), occlusion-hiz "
                          "(max-depth mip pyramid)", str, choices=MODES),
        # compute by default: 1.7x faster a pass at 10^6 on llvmpipe (docs/settings.md)
        "cull_stage": Option("compute", "what runs a culling pass: 'compute' (a compute "
                             "shader appending the kept droplets with an atomic counter) or "
                             "'feedback' (transform feedback through a geometry shader, the "
                             "paper; the same droplets, in another order)", str,
                             choices=STAGES),
        "small_px": Option(0.0, "cull droplets whose projected radius is below this many "
                           "pixels (0 = off); works with every culling mode", float, lo=0,
                           hi=1000),
        # a diagnostic, off the prepared path unless asked: it was 15.5 s of the 15.7 s
        # prepare of tire spray 10^6 with culling on (CPU point-triangle distances)
        "count_crossing": Option(0, "1: count the droplets whose sphere crosses an occluder "
                                 "surface (the case culling could let pop) into "
                                 "counts.surface_crossing", int, lo=0, hi=1),
        "coverage": Option("raster", "a droplet's share of a pixel: 'raster' (the pixel "
                           "centre is in or out, the paper) or 'analytic' (the exact area of "
                           "its projected disc in the pixel, blended; needs peel layers to "
                           "show what the uncovered part sees)", str,
                           choices=("raster", "analytic")),
        "shade_samples": Option(1, "with coverage = analytic: points of the covered part of a "
                                "pixel the droplet is shaded at and averaged over (1: its "
                                "centroid; 4, 9: a 2 x 2, 3 x 3 Gauss rule)", int,
                                choices=(1, 4, 9), lo=1, hi=9),
        "local_env": Option("cubemap", "what refracted and reflected rays see: 'cubemap' (the "
                            "environment only, the paper), 'screen' (the opaque scene traced in "
                            "screen space, the cubemap where the trace misses), 'probe' (the "
                            "opaque scene as a cube map from the droplets' centroid, rendered "
                            "each frame, parallax-corrected), 'probe+screen', or 'trace' (the "
                            "occluders' own triangles, ray traced: exactly the occluder a ray "
                            "meets, the cubemap where it meets none)", str,
                            choices=("cubemap", "screen", "probe", "probe+screen", "trace")),
        "sun_model": Option("physical", "the sun's light from a droplet: 'physical' (a "
                            "sphere's scattering by order, p = 0 ... 8: Fresnel per "
                            "polarisation, the rainbows, absorption along the chords, the sun's "
                            "disc, the roughness; each order a splat at its exit point, from a "
                            "table traced once per material) or 'paper' (the paper's Lambert + "
                            "Cook-Torrance lobes at the front and back points, the refracted sun "
                            "by the entry solver)", str, choices=("physical", "paper")),
        "sun_shadow": Option("none", "the occluders' shadow on droplets: 'none' (the sun "
                             "reaches every droplet, the paper) or 'occluders' (a ray toward "
                             "the sun from each droplet's centre through the occluders' "
                             "triangles: behind one, a droplet gets no sun)", str,
                             choices=("none", "occluders")),
        # chosen by measurement: at tire spray 10^4 (640x360) 2 px is the fastest setting on
        # the speed-against-error front and beats the paper's full model (0) on both
        # (docs/measurements/gl-defaults-tire-spray-1e4-640x360.md); 0 is the paper's
        "shade_lod_px": Option(2.0, "shading level of detail: droplets whose projected radius "
                               "is below this many output pixels take the sun's light from a "
                               "table of the full model's average over their disc (baked at "
                               "prepare) instead of solving every refracted sun path per "
                               "pixel; 0 = off (the paper)", float, lo=0, hi=1000),
        "shade_lod_env": Option("table", "with shade_lod_px: the environment's light on a "
                                "level-of-detail droplet: 'table' (the full model's average "
                                "over its disc per view direction, baked at prepare, plus "
                                "what the local scene adds, on 8 points of the disc, so the "
                                "droplet is shaded once, in the vertex stage) or 'pixel' "
                                "(per pixel, as the full model)", str,
                                choices=("table", "pixel")),
        "interdroplet": Option("none", "light between droplets: 'none' (a droplet sees only "
                               "the scene, the paper) or 'medium' (rays leaving a droplet "
                               "pass through the other droplets as a medium of their "
                               "cross-sections on a grid, and see the droplets they meet; the "
                               "sun reaching a droplet is dimmed by those toward it)", str,
                               choices=("none", "medium")),
        "probe_size": Option(128, "local_env probe: pixels per cube face", int, lo=8, hi=2048),
        "device": Option(-1, "EGL device index; -1 = the driver's default", int, lo=-1, hi=64),
    }

    # -- what a backend says ----------------------------------------------------------------
    def defines(self, settings) -> dict:
        return {}

    def uniforms(self, scene, settings) -> dict:
        return {}

    def groups(self, scene, settings) -> list[GroupSpec]:
        """The droplet groups and how each is drawn; one group of every droplet unless a
        backend splits them."""
        return [GroupSpec("droplets", np.arange(scene.count), self.stages, self.draw_mode, {})]

    def patch_batch(self, scene, settings) -> int:
        """Droplets per draw call; unlimited unless a backend's draws must be split."""
        return max(scene.count, 1)

    def extra_counts(self) -> dict:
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

    # -- set-up -----------------------------------------------------------------------------
    def prepare(self, scene: Scene, settings: dict) -> None:
        self.scene, self.s = scene, settings
        self.slowdown = planted_slowdown()
        dev = settings["device"] if settings["device"] >= 0 else egl_device_env()
        self.ctx = create_context(dev)
        self.device = device_string(self.ctx)
        ss = settings["supersample"]
        w, h = scene.camera.resolution
        self.out_size, self.size = (w, h), (w * ss, h * ss)
        self.opaque = OpaqueScene(self.ctx, scene, self.size)
        self.probe = (Probe(self.ctx, scene, settings["probe_size"])
                      if "probe" in settings["local_env"] else None)
        self.trace = (OccluderTrace(self.ctx, scene) if scene.occluders and (
            settings["local_env"] == "trace" or settings["sun_shadow"] == "occluders")
            else None)
        self._compile(scene, settings)
        self._allocate()
        self._prepare_culling(scene, settings)

    def _compile(self, scene, settings):
        """Each group's droplet programs (layer 0, and later layers that peel), compose,
        resolve."""
        ctx = self.ctx
        self.defs = self._defines(scene, settings)
        specs = self._lod_split(self.groups(scene, settings), scene, settings)
        self.medium = (Medium(ctx, scene.droplets.centers, scene.droplets.radii)
                       if self.defs["INTERDROPLET"] and scene.count else None)
        self.uni = self._uniforms(scene, settings)
        # the physical sun's table serves every droplet (splats); the paper's, those shaded
        # by the level of detail
        self.sun_table = self._table(SunTable, "SUN_SPLATS" if self.defs["SUN_SPLATS"]
                                     else "SUN_TABLE", specs, scene)
        self.env_table = self._table(EnvTable, "DROPLET_FLAT", specs, scene)
        self.medium_tables = self._medium_tables(specs, scene)
        if self.medium is not None:
            self.medium.bake_light(ctx, self.defs, self.uni, self.env_table,
                                   scene.droplets.radii, self.trace)
        # run.json's defines: the shared ones and every group's own (SUN_TABLE, ...)
        self.defines_used = sorted({k for k, v in self.defs.items() if v} |
                                   {k for sp in specs if len(sp.ids)
                                    for k, v in sp.defines.items() if v})
        self._droplet_programs(specs, scene.droplets)
        self._screen_programs(settings)

    def _defines(self, scene, settings) -> dict:
        """The shading library's switches shared by every group's programs."""
        m, sun = scene.material, scene.sun
        has_sun = max(sun.irradiance) > 0
        return {"HAS_ENV": self.opaque.has_env, "HAS_SUN": has_sun,
                "SUN_SPLATS": has_sun and settings["sun_model"] == "physical",
                "HAS_DIFFUSE": m.diffuse_weight > 0,
                "HAS_ABSORPTION": max(m.absorption) > 0,
                "COMPOSITE_OPAQUE": settings["composite"] == "opaque",
                "PATHS_FIRST": settings["refracted_paths"] == "first",
                "ENV_ORDERS": settings["env_orders"],
                "COVERAGE_ANALYTIC": settings["coverage"] == "analytic",
                "LOCAL_SCREEN": "screen" in settings["local_env"],
                "LOCAL_PROBE": "probe" in settings["local_env"],
                "LOCAL_TRACE": (self.trace is not None
                                and settings["local_env"] == "trace"),
                "OCCLUDER_SHADOW": (self.trace is not None and max(sun.irradiance) > 0
                                    and settings["sun_shadow"] == "occluders"),
                "ADAPTIVE_PEEL": settings["peel_epsilon"] > 0,
                "INTERDROPLET": settings["interdroplet"] == "medium",
                "ABUFFER": settings["depth_order"] == "abuffer",
                # the droplet index per texel is read only by the cascade's peel layers
                "WRITE_ID": (settings["culling"] == "cascade"
                             and settings["depth_order"] == "peel"),
                "SHADE_GRID": ({1: None, 4: 2, 9: 3}[settings["shade_samples"]]
                               if settings["coverage"] == "analytic" else None),
                **self.defines(settings)}

    def _uniforms(self, scene, settings) -> dict:
        m, sun = scene.material, scene.sun
        return {**camera_uniforms(scene), "u_frustum": frustum_uniform(scene),
                "u_ior": m.ior, "u_rough": m.roughness,
                "u_sun_dir": tuple(np.asarray(sun.direction) / np.linalg.norm(sun.direction)),
                "u_sun_E": sun.irradiance, "u_diffuse": m.diffuse_weight,
                "u_chi": m.absorption, "u_size": self.size,
                "u_inv_view_proj": inv_view_proj(scene),
                **(self.probe.uniforms() if self.probe is not None else {}),
                **(self.trace.uniforms if self.trace is not None else {}),
                **(self.medium.uniforms if self.medium is not None else {}),
                **self._peel_uniforms(settings),
                **self.uniforms(scene, settings)}

    def _droplet_programs(self, specs, d):
        ctx = self.ctx
        self.groups_ = []
        for spec in specs:
            if len(spec.ids) == 0:
                continue
            defs = {**self.defs, **spec.defines}
            progs = [program(ctx, {**defs, "PEEL": False}, **spec.stages),
                     program(ctx, {**defs, "PEEL": True}, **spec.stages)]
            set_uniforms(progs, spec.uniforms)
            vbo = ctx.buffer(droplet_records(d.centers[spec.ids], d.radii[spec.ids], spec.ids))
            self.groups_.append(DropletGroup(spec.name, spec.ids, spec.draw_mode, vbo, progs))
        if self.groups_:                 # an empty scene has no droplet program
            set_uniforms([p for g in self.groups_ for p in g.progs], self.uni)

    def _screen_programs(self, settings):
        """The full-screen passes: compose (a peel layer over what is accumulated) and
        resolve (the supersampled layers or the A-buffer's lists to the output)."""
        ctx = self.ctx
        opaque = self.defs["COMPOSITE_OPAQUE"]
        self.compose = {first: program(ctx, {"FIRST": first, "COMPOSITE_OPAQUE": opaque},
                                       vertex_shader="fullscreen.vert",
                                       fragment_shader="compose.frag")
                        for first in (False, True)}
        # with / without layers accumulated before the last; the A-buffer's one pass has
        # nothing accumulated, and its lists' resolve
        if self.defs["ABUFFER"]:
            self.resolve = {False: program(ctx, {"SS": settings["supersample"],
                                                 "COMPOSITE_OPAQUE": opaque,
                                                 "ABUF_DEPTH": abuffer_lib.DEPTH},
                                           vertex_shader="fullscreen.vert",
                                           fragment_shader="abuffer_resolve.frag")}
        else:
            self.resolve = {acc: program(ctx, {"SS": settings["supersample"], "HAS_ACC": acc,
                                               "COMPOSITE_OPAQUE": opaque},
                                         vertex_shader="fullscreen.vert",
                                         fragment_shader="resolve.frag")
                            for acc in (False, True)}
        self.compose_vao = {first: ctx.vertex_array(p, []) for first, p in self.compose.items()}
        self.resolve_vao = {acc: ctx.vertex_array(p, []) for acc, p in self.resolve.items()}
        self._vaos = {}

    def _table(self, cls, define, specs, scene):
        """The level of detail's table `cls` over the droplets of the groups with `define`
        (None if there are none); those groups get its uniforms. The light between droplets
        reads both tables (what a droplet met looks like) in every group."""
        if self.defs["INTERDROPLET"] and (cls is EnvTable or self.defs["HAS_SUN"]):
            if scene.environment.type not in SYMMETRIC:
                raise ValueError(f"interdroplet = medium needs an environment that depends "
                                 f"on elevation only ({', '.join(SYMMETRIC)})")
            on = [sp for sp in specs if len(sp.ids)]
        else:
            on = [sp for sp in specs if (sp.defines.get(define) or self.defs.get(define))
                  and len(sp.ids)]
        if not on:
            return None
        if self.opaque.env_tex is not None:
            bind({"env": self.opaque.env_tex})          # the bake reads the environment
        ids = np.concatenate([sp.ids for sp in on])
        kw = ({"sun_radius": math.radians(scene.sun.angular_radius_deg)} if cls is SunTable
              else {})
        table = cls(self.ctx, self.defs, self.uni, scene.droplets.radii[ids],
                    inputs=(self.opaque.env_digest,), **kw)
        for sp in on:
            sp.uniforms.update(table.uniforms)
        return table

    def _medium_tables(self, specs, scene) -> dict:
        """The light between droplets' tables for the droplets shaded once (texture name ->
        texture), baked from the environment and sun tables."""
        flat = [sp for sp in specs if sp.defines.get("DROPLET_FLAT") and len(sp.ids)]
        if self.medium is None or not flat:
            return {}
        uni = {**self.uni, **self.env_table.uniforms,
               **(self.sun_table.uniforms if self.sun_table is not None else {})}
        bind({"env_table": self.env_table.color, "env_table_t": self.env_table.transmit,
              **(self.sun_table.textures() if self.sun_table is not None else {})})
        radii = scene.droplets.radii
        inputs = (self.opaque.env_digest, self.env_table.key,
                  self.sun_table.key if self.sun_table is not None else None)
        out = {"medium_table": EnvTable(self.ctx, self.defs, uni, radii, medium=1,
                                        inputs=inputs).color}
        if self.defs["HAS_SUN"]:
            out["medium_table_sun"] = EnvTable(self.ctx, self.defs, uni, radii, medium=2,
                                               inputs=inputs).color
        return out

    def _peel_uniforms(self, settings) -> dict:
        """Adaptive peeling's transmittance threshold: epsilon over the brightest radiance
        behind (environment, occluder textures; a sun glint seen through a droplet can be
        brighter, and is not bounded by it)."""
        eps = settings["peel_epsilon"]
        if eps <= 0:
            return {}
        return {"u_peel_tau": eps / max(self.opaque.brightest, 1e-30)}

    def _lod_split(self, specs, scene, settings) -> list[GroupSpec]:
        """Each group split by the shading level of detail: droplets below shade_lod_px
        (projected radius, output pixels) in a copy of the group with the sun table, and
        shaded once per droplet where the environment's share can be tabulated (an
        environment that depends on elevation only)."""
        px = settings["shade_lod_px"]
        flat = (settings["shade_lod_env"] == "table"
                and scene.environment.type in SYMMETRIC)
        if px <= 0 or not (self.defs["HAS_SUN"] or flat):
            return specs
        lod_defs = {"SUN_TABLE": self.defs["HAS_SUN"], "DROPLET_FLAT": flat}
        small = projected_radius_px(scene) < px
        out = []
        for sp in specs:
            lod = small[sp.ids]
            out += [GroupSpec(sp.name, sp.ids[~lod], sp.stages, sp.draw_mode, sp.defines,
                              dict(sp.uniforms)),
                    GroupSpec(sp.name + "-lod", sp.ids[lod], sp.stages, sp.draw_mode,
                              {**sp.defines, **lod_defs}, dict(sp.uniforms))]
        return out

    def _allocate(self):
        """Two peel layers and two accumulators (ping-pong), and the output target."""
        ctx, size = self.ctx, self.size

        def layer():
            c, t = ctx.texture(size, 4, dtype="f4"), ctx.texture(size, 4, dtype="f4")
            i, z = ctx.texture(size, 1, dtype="u4"), ctx.depth_texture(size)
            z.compare_func = ""
            return Layer(ctx.framebuffer([c, t, i], z), c, t, z, i)

        def accum():
            c, t = ctx.texture(size, 4, dtype="f4"), ctx.texture(size, 4, dtype="f4")
            return Accum(ctx.framebuffer([c, t]), c, t)

        self.layers = [layer(), layer()]
        self.accs = [accum(), accum()]
        self.abuffer = None
        if self.defs["ABUFFER"]:
            self.abuffer = ABuffer(ctx, size, self.defs["COMPOSITE_OPAQUE"])
            progs = [p for g in self.groups_ for p in g.progs] + list(self.resolve.values())
            set_uniforms(progs, self.abuffer.uniforms())
        self.out_tex = ctx.texture(self.out_size, 4, dtype="f4")
        self.out_cov = ctx.texture(self.out_size, 1, dtype="f4")
        self.out_fbo = ctx.framebuffer([self.out_tex, self.out_cov])

    def _prepare_culling(self, scene, settings):
        """Each group's culler (if any) and draw batch, and the compute shader that splits a
        culled draw into batches."""
        ctx, ss = self.ctx, settings["supersample"]
        from scenes.visibility import surface_crossing
        # the case the paper's culling lets pop: counted only when asked (it costs seconds)
        culls = settings["culling"] != "none" or settings["small_px"] > 0
        self.crossing = (int(surface_crossing(scene).sum()) if scene.occluders else 0) \
            if settings["count_crossing"] else None
        ctx.patch_vertices = 1
        batch = self.patch_batch(scene, settings)
        hiz = None
        for g in self.groups_:
            n = len(g.ids)
            if culls:
                g.culler = Culler(ctx, settings["culling"], settings["small_px"] * ss, n,
                                  self.size,
                                  {**camera_uniforms(scene), "u_frustum": self.uni["u_frustum"],
                                   "u_px_scale": scene.camera.px_scale * ss,
                                   **self._peel_uniforms(settings)},
                                  self.opaque.depth, hiz,
                                  {k: self.defs[k] for k in ("COMPOSITE_OPAQUE", "ADAPTIVE_PEEL")},
                                  settings["cull_stage"], g.vbo)
                hiz = hiz or g.culler.hiz_source()
            g.batch = min(batch, n)
            if g.culler is not None and g.batch < n:
                g.split = compute(ctx, "split.comp")
                g.n_cmds = -(-n // g.batch)
                g.split_cmds = ctx.buffer(reserve=20 * g.n_cmds)
                g.split["u_batch"].value = g.batch
                g.split["u_commands"].value = g.n_cmds

    def vao(self, g: DropletGroup, prog, buf=None):
        """Vertex array of a program over a group's droplets (buf None) or a culled list."""
        key = (id(prog), buf)
        if key not in self._vaos:
            src = g.vbo if buf is None else g.culler.kept[buf]
            # without the cascade no stage reads the index, and the compiler drops it
            fmt = FORMAT if "in_id" in prog else ("4f 4x", "in_droplet")
            self._vaos[key] = self.ctx.vertex_array(prog, [(src, *fmt)])
        return self._vaos[key]

    def kept_ids(self, k: int) -> np.ndarray:
        """Indices of the droplets culling pass k kept, over every group (for tests)."""
        return np.sort(np.concatenate([np.zeros(0, np.uint32)] +
                                      [g.culler.kept_ids(k) for g in self.groups_]))

    # -- one frame --------------------------------------------------------------------------
    def render(self) -> Frame:
        with self.ctx:                   # current again, whatever context was made since
            t = time.perf_counter()
            frame = self._render()
            if self.slowdown:
                time.sleep(self.slowdown * (time.perf_counter() - t))
            return frame

    def _render(self) -> Frame:
        frame = self._draw_frame()
        # a frame whose A-buffer overflowed is drawn again with room for it (the first frame,
        # a warm-up one, where the scene does not change)
        while self.abuffer is not None and self.abuffer.grow(frame.counts["abuffer_fragments"]):
            frame = self._draw_frame()
        return frame

    def _draw_frame(self) -> Frame:
        timer = Timer(self.ctx)
        self.opaque.draw()
        timer.lap("opaque")
        if self.probe is not None:
            self.probe.draw()
            timer.lap("probe")
        culls = any(g.culler is not None for g in self.groups_)
        cascade = any(g.culler is not None and g.culler.later is not None
                      for g in self.groups_)
        draws = self._cull_first(timer)
        passes = int(culls)
        prims, samples, used, acc, last = [], [], 0, 0, 0
        # an opaque droplet that covers its pixels hides what is behind it: one layer is the
        # whole image (partial coverage shows the layers behind through the rest)
        layers = self.s["peel_layers"] if (self.s["composite"] == "transmit" or
                                           self.s["coverage"] == "analytic") else 1
        if self.abuffer is not None:     # one pass stores every layer
            layers = 1
        for k in range(layers):
            if k > 0 and cascade:
                draws = self._cull_layer(k, draws, acc, timer)
                passes += 1
            p, q = self._draw_layer(k, draws, acc)
            prims.append(p)
            samples.append(q)
            timer.lap(f"peel_{k}")
            if q == 0 and k > 0:
                break
            if k > 0:                    # layer k-1 is not the last: compose it now
                self._compose(k - 1, acc)
                acc += 1
                timer.lap("composite")
            last, used = k, k + 1
            if q == 0:
                break
        img, coverage = self._resolve(self.accs[acc % 2] if acc else None, self.layers[last % 2])
        timer.lap("resolve")
        counts = {"droplets": self.scene.count, "primitives": int(sum(prims)),
                  "culling_passes": self._pass_counts(passes) if culls else [],
                  "surface_crossing": self.crossing, **self.extra_counts(),
                  "primitives_layer0": prims[0] if prims else 0, "layers_used": used,
                  "samples_per_layer": samples, "primitives_per_layer": prims,
                  "groups": {g.name: len(g.ids) for g in self.groups_},
                  **(self.abuffer.counts() if self.abuffer is not None else {})}
        return Frame(img, timer.stages, counts, self.device, coverage=coverage,
                     extra={"defines": self.defines_used})

    def _pass_counts(self, passes) -> list[dict]:
        """Kept / culled per culling pass, summed over the groups."""
        out = []
        for per_group in zip(*(g.culler.pass_counts(passes) for g in self.groups_)):
            row = dict(per_group[0])
            for key in ("input", "kept", "culled"):
                row[key] = sum(r[key] for r in per_group)
            out.append(row)
        return out

    def _cull_first(self, timer) -> list:
        """Each group's culler's first pass over its droplets: (kept buffer, indirect
        command), or None for a group without a culler (draw every droplet)."""
        draws = []
        for g in self.groups_:
            if g.culler is None:
                draws.append(None)
                continue
            if g.culler.build_hiz():
                timer.lap("hiz")
            self.layers[0].fbo.use()      # transform feedback needs a framebuffer bound
            draws.append(g.culler.first_pass(lambda p, g=g: self.vao(g, p)))
        if any(d is not None for d in draws):
            timer.lap("cull_0")
        return draws

    def _bind_peeled(self, k, acc):
        """What adaptive peeling reads before layer k: the accumulated layers (acc of them)
        and layer k-1."""
        if not self.defs["ADAPTIVE_PEEL"] or k == 0:
            return
        prev = self.layers[(k - 1) % 2]
        bind({"layer_color": prev.color, "layer_transmit": prev.transmit,
              "acc_transmit": self.accs[acc % 2].transmit})
        progs = [g.progs[1] for g in self.groups_] + \
            [g.culler.later for g in self.groups_ if g.culler is not None and g.culler.later]
        for prog in progs:
            if "u_has_acc" in prog:
                prog["u_has_acc"].value = int(acc > 0)

    def _cull_layer(self, k, draws, acc, timer) -> list:
        """The cascade: re-cull each group's previous list against the previous layer."""
        prev = self.layers[(k - 1) % 2]
        self._bind_peeled(k, acc)
        out = [g.culler.layer_pass(k, lambda p, b, g=g: self.vao(g, p, b), prev.depth,
                                   prev.ids) if g.culler is not None else d
               for g, d in zip(self.groups_, draws)]
        timer.lap(f"cull_{k}")
        return out

    def _draw_layer(self, k, draws, acc) -> tuple[int, int]:
        """Peel layer k: the droplets behind layer k-1, nearest first. Returns (primitives,
        samples) drawn."""
        import moderngl
        ctx, layer = self.ctx, self.layers[k % 2]
        layer.fbo.use()
        ctx.viewport = (0, 0, *self.size)
        if self.abuffer is None:         # (the A-buffer's pass writes no target)
            layer.fbo.clear(0, 0, 0, 0, depth=1.0)
        # the A-buffer keeps every fragment: no depth test (the shaders test the opaque depth)
        ctx.enable(moderngl.PROGRAM_POINT_SIZE if self.abuffer is not None else
                   moderngl.DEPTH_TEST | moderngl.PROGRAM_POINT_SIZE)
        ctx.depth_func = "<"
        if self.abuffer is not None:
            ctx.memory_barrier()         # the last resolve's cleared heads
            self.abuffer.begin([g.progs[0] for g in self.groups_])
        bind({"opaque_depth": self.opaque.depth, "opaque_color": self.opaque.color})
        if self.probe is not None:
            bind({"probe": self.probe.texture})
        if self.trace is not None:
            bind(self.trace.textures())
        if self.opaque.env_tex is not None:
            bind({"env": self.opaque.env_tex})
        if self.sun_table is not None:
            bind(self.sun_table.textures())
        if self.env_table is not None:
            bind({"env_table": self.env_table.color, "env_table_t": self.env_table.transmit})
        if self.medium is not None:
            bind({"medium": self.medium.texture, "medium_light": self.medium.light,
                  "medium_sun": self.medium.sun, **self.medium_tables})
        if k > 0:
            bind({"prev_depth": self.layers[(k - 1) % 2].depth})
        self._bind_peeled(k, acc)
        q = ctx.query(samples=True, primitives=True)
        with q:
            for g, draw in zip(self.groups_, draws):
                self._draw_group(g, g.progs[min(k, 1)], draw)
        ctx.disable(moderngl.DEPTH_TEST | moderngl.PROGRAM_POINT_SIZE)
        return int(q.primitives), int(q.samples)

    def _draw_group(self, g: DropletGroup, prog, draw):
        import moderngl
        mode = getattr(moderngl, g.draw_mode)
        if draw is None:
            n = len(g.ids)
            for first in range(0, n, g.batch):
                self.vao(g, prog).render(mode, vertices=min(g.batch, n - first), first=first)
        elif g.split is None:
            buf, cmd = draw
            self.vao(g, prog, buf).render_indirect(cmd, mode, count=1)
        else:
            buf, cmd = draw
            cmd.bind_to_storage_buffer(0)
            g.split_cmds.bind_to_storage_buffer(1)
            g.split.run((g.n_cmds + 63) // 64)
            self.ctx.memory_barrier()
            self.vao(g, prog, buf).render_indirect(g.split_cmds, mode, count=g.n_cmds)

    def _compose(self, k, acc):
        """Layer k under the accumulated layers (ping-pong between the two accumulators)."""
        import moderngl
        dst, src, layer = self.accs[(acc + 1) % 2], self.accs[acc % 2], self.layers[k % 2]
        dst.fbo.use()
        bind({"acc_color": src.color, "acc_transmit": src.transmit,
              "layer_color": layer.color, "layer_transmit": layer.transmit})
        self.compose_vao[k == 0].render(moderngl.TRIANGLES, vertices=3)

    def _resolve(self, acc: Accum | None, layer: Layer):
        """The last layer under the accumulated ones (None: it is the only one), over the
        opaque scene, box-filtered to the output size: (image, coverage)."""
        import moderngl
        self.out_fbo.use()
        self.ctx.viewport = (0, 0, *self.out_size)
        bind({"layer_color": layer.color, "layer_transmit": layer.transmit,
              "opaque_color": self.opaque.color})
        if acc is not None:
            bind({"acc_color": acc.color, "acc_transmit": acc.transmit})
        if self.abuffer is not None:
            self.ctx.memory_barrier()    # the droplet pass's nodes
        self.resolve[acc is not None]["u_out_rows"].value = self.out_size[1]
        self.resolve_vao[acc is not None].render(moderngl.TRIANGLES, vertices=3)
        return read_rgba(self.out_fbo, self.out_size)

    def close(self) -> None:
        ctx = getattr(self, "ctx", None)
        if ctx is not None:
            ctx.release()
            self.ctx = None
