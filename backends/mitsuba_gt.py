"""mitsuba: the ground truth (role 'reference'). The same Scene, path traced with Mitsuba 3
(the dropletpath integrator of backends/_dropletpath.py, or volpath), made comparable with
the GL image as docs/design.md says: the same camera (vertical fov, box pixel
filter, linear float32 RGB), occluders as unlit emitters with the very same mesh and texture,
the same environment bake as a lat-long envmap with the sun painted in as a small disk of the
scene's irradiance, droplets as rough dielectrics with an absorbing interior medium."""
from __future__ import annotations

import math
import time
from functools import lru_cache
from pathlib import Path

import numpy as np

from scenes import Scene
from scenes import environment as envmod
from .base import Backend, Frame, Option
from .llvm import ensure_drjit_llvm

VARIANTS = ("cuda_ad_rgb", "llvm_ad_rgb", "scalar_rgb")


def _mi():
    ensure_drjit_llvm()
    import mitsuba as mi
    return mi


def select_variant(pref: str = "auto") -> str:
    """cuda_ad_rgb on a GPU, else llvm_ad_rgb, else scalar_rgb (the first that renders)."""
    mi = _mi()
    order = VARIANTS if pref == "auto" else (pref,)
    errors = []
    for v in order:
        if v not in mi.variants():
            errors.append(f"{v}: not built")
            continue
        try:
            mi.set_variant(v)
            import drjit as dr
            x = dr.sum(mi.Float([1.0, 2.0]))          # forces the JIT backend to start
            dr.eval(x)
            return v
        except Exception as e:  # noqa: BLE001 - a missing driver is reported, not raised
            errors.append(f"{v}: {str(e).splitlines()[0][:100]}")
    raise RuntimeError("no Mitsuba variant works: " + "; ".join(errors))


# --- droplet geometry: icospheres with analytic normals ------------------------------------

@lru_cache(maxsize=None)
def icosphere(level: int):
    """Unit icosphere: vertices (V,3) float64, faces (F,3) int64 (outward winding), and its
    geometric error 1 - (distance of the nearest face plane from the centre)."""
    t = (1 + 5 ** 0.5) / 2
    v = np.array([[-1, t, 0], [1, t, 0], [-1, -t, 0], [1, -t, 0], [0, -1, t], [0, 1, t],
                  [0, -1, -t], [0, 1, -t], [t, 0, -1], [t, 0, 1], [-t, 0, -1], [-t, 0, 1]],
                 np.float64)
    f = np.array([[0, 11, 5], [0, 5, 1], [0, 1, 7], [0, 7, 10], [0, 10, 11], [1, 5, 9],
                  [5, 11, 4], [11, 10, 2], [10, 7, 6], [7, 1, 8], [3, 9, 4], [3, 4, 2],
                  [3, 2, 6], [3, 6, 8], [3, 8, 9], [4, 9, 5], [2, 4, 11], [6, 2, 10],
                  [8, 6, 7], [9, 8, 1]], np.int64)
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    for _ in range(level):
        edges = np.sort(np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]), axis=1)
        uniq, inv = np.unique(edges, axis=0, return_inverse=True)
        mid = v[uniq[:, 0]] + v[uniq[:, 1]]
        mid /= np.linalg.norm(mid, axis=1, keepdims=True)
        m = inv.reshape(3, -1).T + len(v)          # midpoints of edges 01, 12, 20
        v = np.concatenate([v, mid])
        a, b, c = f[:, 0], f[:, 1], f[:, 2]
        ab, bc, ca = m[:, 0], m[:, 1], m[:, 2]
        f = np.concatenate([np.stack([a, ab, ca], 1), np.stack([b, bc, ab], 1),
                            np.stack([c, ca, bc], 1), np.stack([ab, bc, ca], 1)])
    p = v[f]
    n = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    err = 1.0 - np.abs(np.einsum("fk,fk->f", n, p[:, 0])).min()
    return v, f, float(err)


def mean_scale(level: int) -> float:
    """Icosphere vertices go out to R / (1 - e/2): the faceted silhouette then lies within
    +-e/2 of the sphere's instead of -e..0, so the droplet's area is not biased low and a
    level is good for twice the size."""
    return 1.0 / (1.0 - 0.5 * icosphere(level)[2])


def droplet_levels(scene: Scene, tol_px: float, max_level: int = 6) -> np.ndarray:
    """Subdivision per droplet so its silhouette deviates < tol_px from the sphere's."""
    cam = scene.camera
    c = cam.to_view(scene.droplets.centers)
    z = -c[:, 2]
    d = np.linalg.norm(c, axis=1)
    d_eff = np.maximum(np.where(z > 0, z * z / d, 0.0), 1e-6)
    r_px = scene.droplets.radii.astype(np.float64) * cam.px_scale / d_eff
    errs = np.array([0.5 * icosphere(k)[2] for k in range(max_level + 1)])
    ok = r_px[:, None] * errs[None, :] <= tol_px
    return np.where(ok.any(axis=1), ok.argmax(axis=1), max_level)


def droplet_mesh(scene: Scene, tol_px: float):
    """One merged mesh: positions, analytic normals (float32), faces (uint32), level counts."""
    levels = droplet_levels(scene, tol_px)
    C = scene.droplets.centers.astype(np.float32)
    R = scene.droplets.radii.astype(np.float32)
    pos, nrm, fac, base, hist = [], [], [], 0, {}
    for lv in np.unique(levels):
        idx = np.flatnonzero(levels == lv)
        vt, ft, _ = icosphere(int(lv))
        vt32 = vt.astype(np.float32)
        p = C[idx, None, :] + (R[idx] * np.float32(mean_scale(int(lv))))[:, None, None] * vt32
        pos.append(p.reshape(-1, 3))
        nrm.append(np.broadcast_to(vt32, p.shape).reshape(-1, 3))
        offs = base + np.arange(len(idx), dtype=np.int64)[:, None, None] * len(vt)
        fac.append((ft[None] + offs).reshape(-1, 3))
        base += len(idx) * len(vt)
        hist[int(lv)] = int(len(idx))
    if not pos:
        return None
    return (np.concatenate(pos), np.concatenate(nrm), np.concatenate(fac).astype(np.uint32),
            hist)


# --- environment with the sun painted in ------------------------------------------------------

@lru_cache(maxsize=None)
def _translation_hash() -> str:
    """A change to the scene translation or the integrator makes new GT cache keys."""
    import hashlib
    here = Path(__file__).parent
    h = hashlib.sha256()
    for name in ("mitsuba_gt.py", "_dropletpath.py"):
        h.update((here / name).read_bytes())
    return h.hexdigest()[:12]


def register_dropletpath(mi) -> None:
    """The plugin (backends/_dropletpath.py) binds to the variant active when its module
    ran: another variant in the same process re-runs it."""
    import importlib
    from . import _dropletpath
    if _dropletpath.VARIANT != mi.variant():
        importlib.reload(_dropletpath)


MAX_ENV_WIDTH = 8192       # 8192 x 4096 RGB float32 = 400 MB; finer only costs memory


def sun_envmap(scene: Scene, min_width: int = envmod.LATLONG_SIZE[0]):
    """The lat-long bake plus a disk of the sun's angular radius whose integrated irradiance
    (on a plane facing it) equals the scene's sun irradiance. Texels are small against the
    disk (4 across its radius, up to MAX_ENV_WIDTH: a 0.1 degree sun gets 2.3) so the disk
    is resolved; the irradiance is exact whatever the texel count. Baked in bands of rows
    and painted only near the sun, so memory stays at the image's own size."""
    r = math.radians(scene.sun.angular_radius_deg)
    width = min_width
    while 2 * math.pi / width > r / 4 and width < MAX_ENV_WIDTH:
        width *= 2
    height = width // 2
    env = scene.environment
    img = np.zeros((height, width, 3), np.float32)
    if env.type != "none":
        for r0 in range(0, height, 256):
            rows = range(r0, min(r0 + 256, height))
            img[r0:rows.stop] = envmod.radiance(env, envmod.latlong_dirs(width, height, rows))
    E = np.asarray(scene.sun.irradiance, np.float64)
    if E.max() <= 0:
        return img
    to_sun = -np.asarray(scene.sun.direction, np.float64)
    to_sun /= np.linalg.norm(to_sun)
    texel = 2 * math.pi / width
    reach = r + 4 * texel                                # the disk and its anti-aliased rim
    theta_sun = math.acos(np.clip(to_sun[1], -1, 1))
    lo = max(0, int((theta_sun - reach) / math.pi * height) - 1)
    hi = min(height, int((theta_sun + reach) / math.pi * height) + 2)
    rows = range(lo, hi)
    dirs = envmod.latlong_dirs(width, height, rows)
    cosg = np.clip(dirs @ to_sun, -1, 1)
    near = cosg > math.cos(reach)
    gamma = np.arccos(cosg[near])
    cover = np.clip((r - gamma) / texel + 0.5, 0.0, 1.0)          # anti-aliased edge
    theta = np.arccos(np.clip(dirs[..., 1][near], -1, 1))
    omega = texel * (math.pi / height) * np.sin(theta)
    weight = (cover * omega * cosg[near]).sum()
    band = img[lo:hi].astype(np.float64)
    band[near] += cover[:, None] * (E / weight)[None, :]
    img[lo:hi] = band
    return img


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
        mi = _mi()
        return {"mitsuba": mi.__version__, "variant": select_variant(settings["variant"]),
                "translation": _translation_hash()}

    def prepare(self, scene: Scene, settings: dict) -> None:
        if settings["supersample"] != 1:
            from scenes import InputError
            raise InputError("--set supersample", "the path tracer integrates each pixel's "
                             "area already; leave supersample at 1 for mitsuba")
        self.variant = select_variant(settings["variant"])
        mi = _mi()
        import drjit as dr
        self.mi, self.dr = mi, dr
        self.scene, self.s = scene, settings
        self.counts = {"droplets": scene.count}
        if settings["ablation"] != "none" and settings["integrator"] != "dropletpath":
            from scenes import InputError
            raise InputError("--set ablation", "needs integrator=dropletpath")
        t = time.perf_counter()
        self.mi_scene = mi.load_dict(self.scene_dict())
        if settings["ablation"] != "none":
            # the scene a path continues in after its camera ray met a droplet
            self.mi_scene.integrator().bounce_scene = mi.load_dict(
                self.scene_dict(occluders=False))
        self.load_ms = (time.perf_counter() - t) * 1e3
        self.frame_index = 0

    # -- translation ------------------------------------------------------------------------
    def _mesh(self, name, p, f, props, normals=None, uv=None):
        mi = self.mi
        m = mi.Mesh(name, len(p), len(f), props=props, has_vertex_normals=normals is not None,
                    has_vertex_texcoords=uv is not None)
        params = mi.traverse(m)
        params["vertex_positions"] = mi.Float(np.ascontiguousarray(p, np.float32).ravel())
        params["faces"] = mi.UInt32(np.ascontiguousarray(f, np.uint32).ravel())
        if normals is not None:
            params["vertex_normals"] = mi.Float(np.ascontiguousarray(normals, np.float32).ravel())
        if uv is not None:
            params["vertex_texcoords"] = mi.Float(np.ascontiguousarray(uv, np.float32).ravel())
        params.update()
        return m

    def _props(self, **items):
        props = self.mi.Properties()
        for k, v in items.items():
            props[k] = v
        return props

    def droplet_bsdf(self):
        m = self.scene.material
        d = {"type": "roughdielectric", "int_ior": m.ior, "ext_ior": 1.0,
             "alpha": m.roughness, "distribution": "ggx"}
        if m.diffuse_weight > 0:
            # the paper's Lambert term has no counterpart in a clear droplet; blended in
            d = {"type": "blendbsdf", "weight": m.diffuse_weight, "bsdf_0": d,
                 "bsdf_1": {"type": "diffuse", "reflectance": {"type": "rgb", "value": 1.0}}}
        return d

    def droplet_medium(self):
        chi = np.asarray(self.scene.material.absorption, np.float64)
        if chi.max() <= 0:
            return None
        scale = float(chi.max())        # RGB sigma_t must lie in [0, 1]: magnitude in scale
        return {"type": "homogeneous", "sigma_t": {"type": "rgb", "value": (chi / scale).tolist()},
                "scale": scale, "albedo": {"type": "rgb", "value": 0.0}}

    def integrator_dict(self, coverage=False):
        register_dropletpath(self.mi)
        if coverage:
            return {"type": "dropletcoverage"}
        if self.s["integrator"] == "volpath":
            return {"type": "volpath", "max_depth": self.s["max_depth"]}
        chi = self.scene.material.absorption
        return {"type": "dropletpath", "max_depth": self.s["max_depth"],
                "chi_r": float(chi[0]), "chi_g": float(chi[1]), "chi_b": float(chi[2]),
                "ablation": self.s["ablation"]}

    def sensor_dict(self):
        mi, cam = self.mi, self.scene.camera
        w, h = cam.resolution
        return {"type": "perspective", "fov": cam.fov_y_deg, "fov_axis": "y",
                "near_clip": cam.near, "far_clip": cam.far,
                "to_world": mi.ScalarTransform4f().look_at(
                    origin=list(cam.position), target=list(cam.target),
                    up=list(np.asarray(cam.up) / np.linalg.norm(cam.up))),
                "sampler": {"type": "independent", "sample_count": self.s["spp"]},
                "film": {"type": "hdrfilm", "width": w, "height": h, "rfilter": {"type": "box"},
                         "pixel_format": "rgb", "component_format": "float32"}}

    def scene_dict(self, coverage=False, occluders=True):
        """coverage=True: droplets as unit emitters over black, for pixel-coverage masks;
        occluders=False: without them (the ablation GTs' bounce scene)."""
        mi, scene = self.mi, self.scene
        d = {"type": "scene", "sensor": self.sensor_dict(),
             "integrator": self.integrator_dict(coverage)}
        black = {"type": "diffuse", "reflectance": {"type": "rgb", "value": 0.0}}
        if not coverage:
            env = sun_envmap(scene)
            if env.max() > 0:
                d["environment"] = {"type": "envmap", "bitmap": mi.Bitmap(env)}
        for i, occ in enumerate(scene.occluders if occluders else ()):
            # in the coverage scene: black, occluding
            p, uv, f = occ.mesh()
            props = {"bsdf": mi.load_dict(black)}
            if not coverage:
                props["emitter"] = mi.load_dict({"type": "area", "radiance": {
                    "type": "bitmap", "bitmap": mi.Bitmap(occ.texture.bake(256)),
                    "filter_type": "nearest", "wrap_mode": "clamp", "raw": True}})
            d[f"occluder_{i}"] = self._mesh(f"occluder_{i}", p, f, self._props(**props), uv=uv)
        if scene.count:
            if coverage:
                look = {"bsdf": black, "emitter": {"type": "area", "radiance": 1.0}}
            else:
                look = {"bsdf": self.droplet_bsdf()}
                med = self.droplet_medium() if self.s["integrator"] == "volpath" else None
                if med is not None:
                    look["interior"] = med
            if self.s["geometry"] == "exact":
                for i, (c, r) in enumerate(zip(scene.droplets.centers.tolist(),
                                               scene.droplets.radii.tolist())):
                    d[f"droplet_{i}"] = {"type": "sphere", "center": c, "radius": r, **look}
                self.counts["spheres"] = scene.count
            else:
                p, n, f, hist = droplet_mesh(scene, self.s["mesh_tol_px"])
                props = self._props(**{k: mi.load_dict(v) for k, v in look.items()})
                d["droplets"] = self._mesh("droplets", p, f, props, normals=n)
                self.counts.update(triangles=int(len(f)), icosphere_levels=hist)
        return d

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
        return Frame(img[..., :3], timings, dict(self.counts), f"Mitsuba {self.mi.__version__} "
                     f"{self.variant}", extra={"spp": self.s["spp"], "seed": seed})

    def extra_coverage(self):
        if not (self.s["coverage_spp"] and self.scene.count):
            return None
        return self.render_coverage(self.s["coverage_spp"])

    def render_coverage(self, spp: int = 64) -> np.ndarray:
        """(H, W) fraction of each pixel's area covered by droplets (unit emitters over black)."""
        s = dict(self.s)
        self.s = {**s, "spp": spp}
        try:
            cov_scene = self.mi.load_dict(self.scene_dict(coverage=True))
            img, _, _ = self._render(cov_scene, self.s["seed"])
        finally:
            self.s = s
        return img[..., :3].mean(axis=-1)
