"""The scene translation: a dropbench Scene and the backend's settings in, a Mitsuba scene
dict out, made comparable with the GL image as docs/design.md says: the same camera (vertical
fov, box pixel filter, linear float32 RGB), occluders as unlit emitters with the very same
mesh and texture, the environment with the sun painted in, droplets as rough dielectrics
with an absorbing interior."""
from __future__ import annotations

import numpy as np

from scenes import Scene
from .arrays import flat
from .environment import sun_envmap
from .geometry import droplet_levels, droplet_mesh, icosphere

BLACK = {"type": "diffuse", "reflectance": {"type": "rgb", "value": 0.0}}


def register_dropletpath(mi) -> None:
    """The plugin (dropletpath.py) binds to the variant active when its module ran: another
    variant in the same process re-runs it."""
    import importlib
    from . import dropletpath
    if dropletpath.VARIANT != mi.variant():
        importlib.reload(dropletpath)


def mesh(mi, name, p, f, props, normals=None, uv=None):
    m = mi.Mesh(name, len(p), len(f), props=props, has_vertex_normals=normals is not None,
                has_vertex_texcoords=uv is not None)
    params = mi.traverse(m)
    params["vertex_positions"] = flat(mi.Float, p)
    params["faces"] = flat(mi.UInt32, f, np.uint32)
    if normals is not None:
        params["vertex_normals"] = flat(mi.Float, normals)
    if uv is not None:
        params["vertex_texcoords"] = flat(mi.Float, uv)
    params.update()
    return m


def properties(mi, **items):
    props = mi.Properties()
    for k, v in items.items():
        props[k] = v
    return props


def droplet_bsdf(material) -> dict:
    d = {"type": "roughdielectric", "int_ior": material.ior, "ext_ior": 1.0,
         "alpha": material.roughness, "distribution": "ggx"}
    if material.diffuse_weight > 0:
        # the paper's Lambert term has no counterpart in a clear droplet; blended in
        d = {"type": "blendbsdf", "weight": material.diffuse_weight, "bsdf_0": d,
             "bsdf_1": {"type": "diffuse", "reflectance": {"type": "rgb", "value": 1.0}}}
    return d


def droplet_medium(material) -> dict | None:
    chi = np.asarray(material.absorption, np.float64)
    if chi.max() <= 0:
        return None
    scale = float(chi.max())        # RGB sigma_t must lie in [0, 1]: magnitude in scale
    return {"type": "homogeneous", "sigma_t": {"type": "rgb", "value": (chi / scale).tolist()},
            "scale": scale, "albedo": {"type": "rgb", "value": 0.0}}


def integrator_dict(mi, scene: Scene, s: dict, coverage=False) -> dict:
    register_dropletpath(mi)
    if coverage:
        return {"type": "dropletcoverage"}
    if s["integrator"] == "volpath":
        return {"type": "volpath", "max_depth": s["max_depth"]}
    chi = scene.material.absorption
    return {"type": "dropletpath", "max_depth": s["max_depth"],
            "chi_r": float(chi[0]), "chi_g": float(chi[1]), "chi_b": float(chi[2]),
            "ablation": s["ablation"]}


def sensor_dict(mi, cam, spp: int) -> dict:
    w, h = cam.resolution
    return {"type": "perspective", "fov": cam.fov_y_deg, "fov_axis": "y",
            "near_clip": cam.near, "far_clip": cam.far,
            "to_world": mi.ScalarTransform4f().look_at(
                origin=list(cam.position), target=list(cam.target),
                up=list(np.asarray(cam.up) / np.linalg.norm(cam.up))),
            "sampler": {"type": "independent", "sample_count": spp},
            "film": {"type": "hdrfilm", "width": w, "height": h, "rfilter": {"type": "box"},
                     "pixel_format": "rgb", "component_format": "float32"}}


def _occluders(mi, scene: Scene, coverage: bool) -> dict:
    """Occluders as unlit emitters of their texture (in the coverage scene: black, occluding)."""
    d = {}
    for i, occ in enumerate(scene.occluders):
        p, uv, f = occ.mesh()
        props = {"bsdf": mi.load_dict(BLACK)}
        if not coverage:
            props["emitter"] = mi.load_dict({"type": "area", "radiance": {
                "type": "bitmap", "bitmap": mi.Bitmap(occ.texture.bake(256)),
                "filter_type": "nearest", "wrap_mode": "clamp", "raw": True}})
        d[f"occluder_{i}"] = mesh(mi, f"occluder_{i}", p, f, properties(mi, **props), uv=uv)
    return d


def _droplets(mi, scene: Scene, s: dict, coverage: bool, counts: dict) -> dict:
    if coverage:
        look = {"bsdf": BLACK, "emitter": {"type": "area", "radiance": 1.0}}
    else:
        look = {"bsdf": droplet_bsdf(scene.material)}
        med = droplet_medium(scene.material) if s["integrator"] == "volpath" else None
        if med is not None:
            look["interior"] = med
    if s["geometry"] == "exact":
        counts["spheres"] = scene.count
        return {f"droplet_{i}": {"type": "sphere", "center": c, "radius": r, **look}
                for i, (c, r) in enumerate(zip(scene.droplets.centers.tolist(),
                                               scene.droplets.radii.tolist()))}
    p, n, f, hist = droplet_mesh(scene, s["mesh_tol_px"])
    props = properties(mi, **{k: mi.load_dict(v) for k, v in look.items()})
    counts.update(triangles=int(len(f)), icosphere_levels=hist)
    return {"droplets": mesh(mi, "droplets", p, f, props, normals=n)}


def environment(mi, scene: Scene):
    """The environment emitter (sun_envmap), loaded; None for a black one."""
    img = sun_envmap(scene)
    return mi.load_dict({"type": "envmap", "bitmap": mi.Bitmap(img)}) if img.max() > 0 else None


def scene_dict(mi, scene: Scene, s: dict, counts: dict, coverage=False, occluders=True,
               env=None) -> dict:
    """coverage=True: droplets as unit emitters over black, for pixel-coverage masks;
    occluders=False: without them (the ablation GTs' bounce scene); env: the environment
    emitter (environment(); none in the coverage scene). counts gets what was built."""
    d = {"type": "scene", "sensor": sensor_dict(mi, scene.camera, s["spp"]),
         "integrator": integrator_dict(mi, scene, s, coverage)}
    if occluders:
        d.update(_occluders(mi, scene, coverage))
    if scene.count:
        d.update(_droplets(mi, scene, s, coverage, counts))
    if env is not None and not coverage:
        # last: where the nested dict it replaces put it among the scene's emitters, whose
        # order decides what each emitter sample picks (the golden GT frame holds it)
        d["environment"] = env
    return d


def droplet_offsets(scene: Scene, s: dict) -> np.ndarray:
    """Per droplet, in radii: how far outside the exact sphere a ray must start to be outside
    the droplet as rendered (an icosphere's facets lie within +-e/2 of the sphere, e its
    level's geometric error: geometry.mean_scale)."""
    if s["geometry"] == "exact":
        return np.full(scene.count, 1e-3)
    errs = np.array([icosphere(k)[2] for k in range(7)])
    return 0.5 * errs[droplet_levels(scene, s["mesh_tol_px"])] * 1.05 + 1e-3
