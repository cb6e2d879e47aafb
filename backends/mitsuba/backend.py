"""mitsuba: the ground truth (role 'reference'). The same Scene, path traced with Mitsuba 3
(the dropletpath integrator, or volpath) after the translation of translate.py."""
from __future__ import annotations

import math
import time
from functools import lru_cache
from pathlib import Path

import numpy as np

from scenes import Scene
from ..base import Backend, Frame, Option, cpu_model
from . import focus, sun_nee, translate, variants
from .environment import SunDisc
from .variants import VARIANTS, select_variant


@lru_cache(maxsize=None)
def _translation_hash() -> str:
    """A change to the scene translation or the integrator makes new GT cache keys."""
    import hashlib
    h = hashlib.sha256()
    for f in sorted(Path(__file__).parent.glob("*.py")):
        h.update(f.read_bytes())
    return h.hexdigest()[:12]


class MitsubaBackend(Backend):
    role = "reference"
    options = {
        "spp": Option(64, "samples per pixel", int, lo=1, hi=1 << 20),
        "seed": Option(0, "sampler seed", int, lo=0, hi=2**31 - 1),
        "max_depth": Option(32, "maximum path depth", int, lo=2, hi=1024),
        "integrator": Option("dropletpath", "dropletpath (Beer-Lambert applied exactly) or "
                             "volpath (an albedo-0 medium: the same expectation, with the "
                             "transmittance sampled)", str, choices=("dropletpath", "volpath")),
        "ablation": Option("none", "remove what the GL model leaves out (dropletpath): "
                           "'envonly' -- after the camera ray's droplet hit, no occluders; "
                           "'isolated' -- and no other droplets", str,
                           choices=("none", "envonly", "isolated")),
        "geometry": Option("mesh", "droplets as one icosphere mesh, or one 'exact' sphere each",
                           str, choices=("mesh", "exact")),
        "mesh_tol_px": Option(0.1, "icosphere silhouette error allowed, in pixels", float,
                              lo=1e-4, hi=10),
        "sun": Option("nee", "how the sun's light through the first droplet a camera ray meets "
                      "is estimated: 'nee' (each order found per droplet and splatted where it "
                      "leaves, sun_nee.py; the path tracer does the rest) or 'pathtraced' (met "
                      "by chance, as every other path: the cross-check)", str,
                      choices=("nee", "pathtraced")),
        "sun_beyond_first": Option("table", "with sun = nee: the sun through each droplet a "
                                   "path enters after its first vertex (a glint seen in "
                                   "another droplet): 'table' (the orders' table averaged over "
                                   "the droplet's disc, sun_nee.FarField) or 'pathtraced' (met "
                                   "by chance)", str, choices=("table", "pathtraced")),
        "sun_polarisation": Option("fresnel", "with sun = nee: Fresnel of the sun's orders per "
                                   "polarisation ('fresnel', as light is) or averaged at each "
                                   "interface ('rgb', as the path tracer's RGB mode has it)",
                                   str, choices=("fresnel", "rgb")),
        "sun_rays": Option(sun_nee.RAYS, "with sun = nee: rays traced at one sphere to measure "
                           "the orders' table", int, lo=1 << 12, hi=1 << 26),
        "outside_share": Option(0.125, "share of spp rendered at pixels farther than "
                                f"{focus.MARGIN_PX} px from every droplet, which no droplet "
                                "score reads (focus.py; 1 = mi.render: every pixel at spp, "
                                "pixel positions not stratified)", float,
                                lo=1e-3, hi=1.0),
        "variant": Option("auto", "Mitsuba variant", str, choices=("auto",) + VARIANTS),
        "coverage_spp": Option(16, "spp of the droplet-coverage mask rendered with the first "
                               "frame (0 = none)", int, lo=0, hi=4096),
        "warmup": Option(0, "untimed frames before timing", int, lo=0, hi=100),
        "frames": Option(1, "timed frames", int, lo=1, hi=1000),
    }

    @classmethod
    def available(cls):
        try:
            return True, select_variant("auto")
        except Exception as e:  # noqa: BLE001
            return False, str(e)

    def cache_identity(self, settings):
        mi = variants.load()
        variant = select_variant(settings["variant"])
        return {"mitsuba": mi.__version__, "variant": variant,
                "cpu": None if variant.startswith("cuda") else cpu_model(),
                "translation": _translation_hash()}

    def prepare(self, scene: Scene, settings: dict) -> None:
        if settings["supersample"] != 1:
            from scenes import InputError
            raise InputError("--set supersample", "the path tracer integrates each pixel's "
                             "area already; leave supersample at 1 for mitsuba")
        self.variant = select_variant(settings["variant"])
        mi = variants.load()
        import drjit as dr
        self.mi, self.dr = mi, dr
        self.scene, self.s = scene, settings
        self.counts = {"droplets": scene.count}
        if settings["ablation"] != "none" and settings["integrator"] != "dropletpath":
            from scenes import InputError
            raise InputError("--set ablation", "needs integrator=dropletpath")
        self.nee = (settings["sun"] == "nee" and max(scene.sun.irradiance) > 0
                    and scene.count > 0)
        if self.nee and settings["integrator"] != "dropletpath":
            from scenes import InputError
            raise InputError("--set integrator", "volpath has no sun estimator: add "
                             "sun=pathtraced to compare it")
        t = time.perf_counter()
        self.table = self._sun_table() if self.nee else None
        env = translate.environment(mi, scene)
        bounce = None
        if settings["ablation"] != "none":
            # the scene a path continues in after its camera ray met a droplet. It shares the
            # environment (building an envmap's sampling distribution takes 0.5 s), and is
            # loaded first: an envmap's bounding sphere, which bounds its shadow rays, is that
            # of the last scene that took it (Emitter.set_scene), and the full scene's holds
            # this one's
            bounce = mi.load_dict(self._scene_dict(occluders=False, env=env))
        self.mi_scene = mi.load_dict(self._scene_dict(env=env))
        if bounce is not None:
            self.mi_scene.integrator().bounce_scene = bounce
        self.sun_image = self._sun_glints(bounce) if self.nee else None
        # loaded before the first frame: a scene loaded later adds instances to the registry
        # that the next frame's kernel dispatches over, and that frame compiles again (1.2 s)
        self.cov_scene = (mi.load_dict(self._scene_dict(coverage=True))
                          if settings["coverage_spp"] and scene.count else None)
        self.load_ms = (time.perf_counter() - t) * 1e3
        self.frame_index = 0
        self.near = None                       # focus.region, made on the first render

    # -- the sun through the first droplet (sun = nee) -----------------------------------------
    def _sun_table(self):
        import json
        m, mi = self.scene.material, self.mi
        return sun_nee.cached_table(mi, json.dumps(translate.droplet_bsdf(m), sort_keys=True),
                                    m.ior, math.radians(self.scene.sun.angular_radius_deg),
                                    self.s["sun_polarisation"] == "fresnel", self.s["sun_rays"])

    def _sun_glints(self, bounce):
        """The estimator's image (the same every frame: it has no noise), and the integrator
        told which paths are now the estimator's."""
        mi, scene = self.mi, self.scene
        integ = self.mi_scene.integrator()
        integ.sun_orders = self.table.orders
        integ.sun_emitter = SunDisc(mi, scene)
        offsets = translate.droplet_offsets(scene, self.s)
        if self.s["sun_beyond_first"] == "table":
            levels = (None if self.s["geometry"] == "exact"
                      else translate.droplet_levels(scene, self.s["mesh_tol_px"]))
            traced = [x for x in (self.mi_scene, bounce) if x]
            lookups = sun_nee.droplet_lookups(traced, scene, levels)
            integ.far_field = sun_nee.FarField(mi, self.table, scene, lookups, offsets, traced)
        g = sun_nee.glints(scene, self.table, offsets)
        to_sun = -np.asarray(scene.sun.direction, np.float64)
        to_sun /= np.linalg.norm(to_sun)
        sun_scene = {"none": self.mi_scene, "envonly": bounce,
                     "isolated": None}[self.s["ablation"]]
        seen = sun_nee.visible(mi, g, scene.camera.position, to_sun, self.mi_scene, sun_scene)
        self.counts.update(sun_orders=self.table.orders, sun_glints=int(seen.sum()))
        return sun_nee.splat(g, seen, scene.camera.resolution)

    def _scene_dict(self, **kw):
        return translate.scene_dict(self.mi, self.scene, self.s, self.counts, **kw)

    # -- rendering ----------------------------------------------------------------------------
    def _render(self, mi_scene, seed, counts=None):
        """counts: (H, W) samples per pixel (focus.py); None: spp in every pixel."""
        mi, dr = self.mi, self.dr
        with dr.scoped_set_flag(dr.JitFlag.KernelHistory, True):
            t = time.perf_counter()
            if counts is None:
                img = mi.render(mi_scene, spp=self.s["spp"], seed=seed)
                arr = np.array(img, dtype=np.float32)      # forces evaluation
            else:
                arr = focus.render(mi, dr, mi_scene, counts, seed)
            wall = (time.perf_counter() - t) * 1e3
            hist = dr.kernel_history()
        compile_ms = sum(k.get("codegen_time", 0.0) + k.get("backend_time", 0.0)
                         for k in hist if not k.get("cache_hit", False))
        return arr, wall, compile_ms

    RESEED_KEYS = ("seed", "spp", "coverage_spp", "warmup", "frames")

    def sample_counts(self):
        """Samples per pixel (focus.render, stratified in the pixel), or None with
        outside_share 1: Mitsuba's own mi.render, spp in every pixel (a cross-check)."""
        if self.s["outside_share"] >= 1:
            return None
        if self.near is None:
            self.near = focus.region(self.scene)
        return focus.sample_counts(self.near, self.s["spp"], self.s["outside_share"])

    def focus_on(self, scene: Scene) -> None:
        self.near = focus.region(scene)

    def reseed(self, scene: Scene, settings: dict) -> None:
        """Render further shards of the prepared scene: only sampling settings may change."""
        changed = {k for k in settings if settings[k] != self.s.get(k)} - set(self.RESEED_KEYS)
        if scene.id != self.scene.id:
            changed.add("scene")
        if changed:
            raise ValueError(f"reseed cannot change {sorted(changed)}: prepare again")
        self.s = dict(settings)
        self.frame_index = 0

    def render(self) -> Frame:
        seed = self.s["seed"] + self.frame_index * 1_000_003   # fresh noise per frame
        self.frame_index += 1
        counts = self.sample_counts()
        img, wall, compile_ms = self._render(self.mi_scene, seed, counts)
        self.counts["samples"] = int(counts.sum() if counts is not None else
                                     self.s["spp"] * img.shape[0] * img.shape[1])
        if self.sun_image is not None:
            img[..., :3] += self.sun_image
        timings = {"compile": compile_ms, "render": max(wall - compile_ms, 0.0)}
        return Frame(img[..., :3], timings, dict(self.counts), self.device,
                     extra={"spp": self.s["spp"], "seed": seed})

    @property
    def device(self) -> str:
        """The variant, and for the CPU ones the CPU: LLVM's code (its floats) follows it."""
        cpu = "" if self.variant.startswith("cuda") else f" on {cpu_model()}"
        return f"Mitsuba {self.mi.__version__} {self.variant}{cpu}"

    def extra_coverage(self):
        if not (self.s["coverage_spp"] and self.scene.count):
            return None
        return self.render_coverage(self.s["coverage_spp"])

    def render_coverage(self, spp: int = 64) -> np.ndarray:
        """(H, W) fraction of each pixel's area covered by droplets (unit emitters over black)."""
        s = dict(self.s)
        self.s = {**s, "spp": spp}
        try:
            if self.cov_scene is None:
                self.cov_scene = self.mi.load_dict(self._scene_dict(coverage=True))
            img, _, _ = self._render(self.cov_scene, self.s["seed"])
        finally:
            self.s = s
        return img[..., :3].mean(axis=-1)
