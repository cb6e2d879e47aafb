"""mitsuba: the ground truth (role 'reference'). The same Scene, path traced with Mitsuba 3
(the dropletpath integrator, or volpath) after the translation of translate.py."""
from __future__ import annotations

import time
from functools import lru_cache
from pathlib import Path

import numpy as np

from scenes import Scene
from ..base import Backend, Frame, Option, cpu_model
from . import translate, variants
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
        t = time.perf_counter()
        self.mi_scene = mi.load_dict(self._scene_dict())
        if settings["ablation"] != "none":
            # the scene a path continues in after its camera ray met a droplet
            self.mi_scene.integrator().bounce_scene = mi.load_dict(
                self._scene_dict(occluders=False))
        self.load_ms = (time.perf_counter() - t) * 1e3
        self.frame_index = 0

    def _scene_dict(self, **kw):
        return translate.scene_dict(self.mi, self.scene, self.s, self.counts, **kw)

    # -- rendering ----------------------------------------------------------------------------
    def _render(self, mi_scene, seed):
        mi, dr = self.mi, self.dr
        with dr.scoped_set_flag(dr.JitFlag.KernelHistory, True):
            t = time.perf_counter()
            img = mi.render(mi_scene, spp=self.s["spp"], seed=seed)
            arr = np.array(img, dtype=np.float32)          # forces evaluation
            wall = (time.perf_counter() - t) * 1e3
            hist = dr.kernel_history()
        compile_ms = sum(k.get("codegen_time", 0.0) + k.get("backend_time", 0.0)
                         for k in hist if not k.get("cache_hit", False))
        return arr, wall, compile_ms

    RESEED_KEYS = ("seed", "spp", "coverage_spp", "warmup", "frames")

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
        img, wall, compile_ms = self._render(self.mi_scene, seed)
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
            cov_scene = self.mi.load_dict(self._scene_dict(coverage=True))
            img, _, _ = self._render(cov_scene, self.s["seed"])
        finally:
            self.s = s
        return img[..., :3].mean(axis=-1)
