"""The gate for every later SSIM: the ground truth and the GL image differ only where the
models differ. Same camera, same occluders, same environment, same pixels."""
import dataclasses as dc
import json

import numpy as np
import pytest

from backends.mitsuba.backend import MitsubaBackend
from backends.mitsuba.environment import MAX_ENV_WIDTH, sun_envmap
from backends.mitsuba.geometry import droplet_levels, icosphere
from harness.score.metrics import SSIM_ARGS as SSIM, tonemap
from scenes import Camera, Droplets, Environment, Scene, Sun
from scenes.generators import generate
from skimage.metrics import structural_similarity
from tests.conftest import run_cli
from tests.gl_helpers import render, single

pytestmark = pytest.mark.mitsuba


def gt(scene, coverage_spp=0, **settings):
    b = MitsubaBackend()
    b.prepare(scene, b.settings(settings))
    fr = b.render()
    cov = b.render_coverage(coverage_spp) if coverage_spp else None
    b.close()
    return fr, cov


@pytest.mark.gl
def test_opaque_only_scene_matches_gl():
    s0 = generate("tire-spray", 10, 0, resolution=(320, 180))
    scene = Scene("opaque", s0.camera, Droplets(np.zeros((0, 3)), np.zeros(0)),
                  sun=s0.sun, occluders=s0.occluders)
    g = render(scene, supersample=4)
    m, _ = gt(scene, spp=64)
    ssim = structural_similarity(tonemap(g.image), tonemap(m.image), **SSIM)
    assert ssim >= 0.99, ssim
    np.testing.assert_allclose(g.image.mean(axis=(0, 1)), m.image.mean(axis=(0, 1)), rtol=2e-3)


@pytest.mark.gl
def test_single_droplet_same_pixels():
    cam = Camera(position=(0, 0, 3), target=(0, 0, 0), resolution=(320, 180))
    scene = single((0.5, 0.2, 0), 0.15, cam=cam)
    g = render(scene, supersample=4)
    _, cov = gt(scene, coverage_spp=256, spp=4)
    a, b = g.coverage > 0.5, cov > 0.5
    iou = (a & b).sum() / (a | b).sum()
    assert iou >= 0.95, iou
    yy, xx = np.mgrid[0:180, 0:320]
    for w in (xx, yy):                       # same centroid: no half-pixel shift
        assert abs((w * g.coverage).sum() / g.coverage.sum()
                   - (w * cov).sum() / cov.sum()) < 0.05


@pytest.mark.parametrize("radius_deg", [0.5, 0.1])
@pytest.mark.mitsuba
def test_sun_disk_has_the_scene_irradiance(radius_deg):
    """A white Lambertian plane facing the sun, lit by the envmap with the painted disk only,
    must show E / pi: checks Mitsuba's lat-long convention and the disk's normalisation --
    also for a disk only ~2 texels across its radius at the capped map width."""
    import mitsuba as mi
    sun = Sun(direction=(0.4, -0.7, -0.59), irradiance=(2.0, 1.0, 0.5),
              angular_radius_deg=radius_deg)
    scene = Scene("sun", Camera(position=(0, 0, 3), target=(0, 0, 0), resolution=(32, 32)),
                  Droplets(np.zeros((0, 3)), np.zeros(0)), sun=sun,
                  environment=Environment(type="none"))
    env = sun_envmap(scene)
    assert env.shape[1] <= MAX_ENV_WIDTH and env.dtype == np.float32
    n = -np.asarray(sun.direction) / np.linalg.norm(sun.direction)
    to_world = mi.ScalarTransform4f().look_at(origin=[0, 0, 0], target=list(n), up=[0, 1, 0])
    d = {"type": "scene", "integrator": {"type": "direct", "emitter_samples": 4},
         "environment": {"type": "envmap", "bitmap": mi.Bitmap(env)},
         "plane": {"type": "rectangle", "to_world": to_world,
                   "bsdf": {"type": "diffuse", "reflectance": {"type": "rgb", "value": 1.0}}},
         "sensor": {"type": "perspective", "fov": 10,
                    "to_world": mi.ScalarTransform4f().look_at(
                        origin=list(n * 2), target=[0, 0, 0], up=[0, 1, 0]),
                    "film": {"type": "hdrfilm", "width": 8, "height": 8,
                             "rfilter": {"type": "box"}}}}
    img = np.asarray(mi.render(mi.load_dict(d), spp=256))
    np.testing.assert_allclose(img.reshape(-1, 3).mean(axis=0), np.array(sun.irradiance) / np.pi,
                               rtol=0.01)


def test_sky_part_of_the_sun_envmap_is_the_plain_bake():
    from scenes import environment as envmod
    scene = generate("tire-spray", 10, 0, (32, 18))
    dark = dc.replace(scene, sun=dc.replace(scene.sun, irradiance=(0.0, 0.0, 0.0)))
    lit = sun_envmap(scene)
    h, w = lit.shape[:2]
    np.testing.assert_array_equal(sun_envmap(dark), envmod.bake_latlong(scene.environment, w, h))
    changed = np.any(lit != sun_envmap(dark), axis=-1)
    rows, cols = np.nonzero(changed)
    d = envmod.latlong_dirs(w, h)[rows, cols]                    # every changed texel is
    to_sun = -np.asarray(scene.sun.direction) / np.linalg.norm(scene.sun.direction)
    reach = np.radians(scene.sun.angular_radius_deg) + 4 * 2 * np.pi / lit.shape[1]
    assert changed.any() and np.all(d @ to_sun > np.cos(reach) - 1e-9)   # near the sun


def test_mesh_and_exact_spheres_agree_within_noise():
    scene = generate("cloud", 1000, 2, resolution=(160, 90))
    mesh0, _ = gt(scene, spp=32, seed=0)
    mesh1, _ = gt(scene, spp=32, seed=1)
    exact, _ = gt(scene, spp=32, seed=2, geometry="exact")
    floor = np.abs(mesh0.image - mesh1.image).mean()
    diff = np.abs(mesh0.image - exact.image).mean()
    assert diff <= 1.1 * floor, (diff, floor)
    s_floor = structural_similarity(tonemap(mesh0.image), tonemap(mesh1.image), **SSIM)
    s_diff = structural_similarity(tonemap(mesh0.image), tonemap(exact.image), **SSIM)
    assert s_diff >= s_floor - 0.01, (s_diff, s_floor)
    assert exact.counts["spheres"] == 1000 and mesh0.counts["triangles"] >= 20 * 1000


def test_icosphere_levels_keep_facets_sub_pixel():
    for k in range(5):
        v, f, err = icosphere(k)
        assert len(f) == 20 * 4 ** k and np.allclose(np.linalg.norm(v, axis=1), 1)
    scene = generate("tire-spray", 2000, 0)
    levels = droplet_levels(scene, 0.1)
    assert levels.min() >= 0 and levels.max() <= 6 and len(np.unique(levels)) >= 2
    # the silhouette of each chosen level is within tol of the sphere's, in pixels
    cam = scene.camera
    z = cam.project(scene.droplets.centers)[:, 2]
    r_px = scene.droplets.radii * 0.5 * cam.resolution[1] / np.tan(np.radians(20)) / z
    half_err = np.array([0.5 * icosphere(k)[2] for k in range(7)])[levels]
    assert (r_px * half_err <= 0.1 * 1.05).mean() > 0.99
    far = generate("hard-cases", 50, 0, params={"case": "subpixel-far"})
    assert droplet_levels(far, 0.1).max() == 0


def test_render_cli_and_gt_cache(tmp_path):
    out = tmp_path / "r"
    args = ["render", "hard-cases:grazing-sun", "--particles", 5, "--resolution", "96x54",
            "--backend", "mitsuba", "--set", "spp=4", "--out", out]
    p = run_cli(*args)
    assert p.returncode == 0, p.stderr
    r = json.loads((out / "run.json").read_text())
    img = np.load(out / "image.npy")
    assert img.shape == (54, 96, 3) and img.dtype == np.float32 and np.isfinite(img).all()
    assert (out / "image.png").exists() and r["frame_ms"] > 0 and r["cache_hit"] is False
    assert r["device"].startswith("Mitsuba") and "compile" in r["stages_ms"]
    p = run_cli(*args[:-1], tmp_path / "again")
    assert p.returncode == 0 and "cache hit" in p.stdout
    r2 = json.loads((tmp_path / "again" / "run.json").read_text())
    assert r2["cache_hit"] is True and r2["frame_ms"] is None
    assert np.array_equal(np.load(tmp_path / "again" / "image.npy"), img)
    p = run_cli(*args[:-3], "spp=5", "--out", tmp_path / "other")   # other settings: a miss
    assert json.loads((tmp_path / "other" / "run.json").read_text())["cache_hit"] is False


def test_a_droplet_cut_by_the_near_plane_covers_and_absorbs():
    """Camera rays that start inside a droplet (near plane through it) see it from behind:
    it still counts as coverage, and the first segment is absorbed like any other."""
    scene = generate("hard-cases", 1, 0, (32, 18), {"case": "near-plane"})
    clear = dc.replace(scene, material=dc.replace(scene.material, absorption=(0.0, 0.0, 0.0)))
    out = {}
    for name, sc in (("absorbing", scene), ("clear", clear)):
        b = MitsubaBackend()
        b.prepare(sc, b.settings({"spp": 16}))
        out[name] = b.render().image
        cov = b.render_coverage(16)
        b.close()
    assert cov.min() > 0.99                         # the droplet fills the whole frame
    red = out["absorbing"][..., 0].mean() / out["clear"][..., 0].mean()
    assert red < 0.3, red                           # chi_r = 20/m over ~0.2 m: T ~ 0.02
