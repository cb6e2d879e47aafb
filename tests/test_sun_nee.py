"""The reference's sun through the first droplet (sun = nee, backends/mitsuba/sun_nee.py),
checked against physics (float64 geometric optics, tests/sphere_optics.py) and against brute
force (the same scene with sun = pathtraced), with planted faults that must fail."""
import json
import math
import os
import subprocess
import sys

import numpy as np
import pytest

from scenes.model import Box, Camera, Checker, Droplets, Environment, Material, Scene, Sun
from tests import sphere_optics as so
from tests.conftest import SMALL_SUN_TABLE, mitsuba

pytestmark = pytest.mark.mitsuba

N = 1.333




def _table(alpha, polarised, rays=1 << 18):
    from backends.mitsuba import sun_nee, translate
    bsdf = translate.droplet_bsdf(Material(roughness=alpha))
    return sun_nee.measure(mitsuba(), json.dumps(bsdf, sort_keys=True), N, math.radians(0.25),
                           polarised, rays)


def _window_ratios(table, polarised, windows):
    from backends.mitsuba import sun_nee
    edges = np.linspace(0, math.pi, sun_nee.BINS + 1)
    solid = 2 * math.pi * (np.cos(edges[:-1]) - np.cos(edges[1:]))
    out = {}
    for p, wins in windows.items():
        go = so.geometric_optics(edges, p, N, polarised) * solid
        tab = table.intensity[p].sum((0, 1)) * solid
        for a, b in wins:
            m = (edges[:-1] >= math.radians(a) - 1e-9) & (edges[1:] <= math.radians(b) + 1e-9)
            out[(p, a, b)] = tab[m].sum() / go[m].sum()
    return out


# windows of each order away from its edges and caustics (a smooth sphere: alpha = 0.001)
WINDOWS = {0: [(20, 40), (60, 80), (100, 120), (140, 160)], 1: [(10, 30), (40, 60)],
           2: [(140, 150), (150, 160)], 3: [(90, 105), (120, 128)]}


@pytest.mark.parametrize("polarised", [False, True])
def test_the_orders_table_is_geometric_optics_for_a_smooth_sphere(polarised):
    t = _table(0.001, polarised)
    assert t.orders >= 3 and abs(t.scattered / math.pi - 1) < 0.005
    bad = {k: round(v, 3) for k, v in _window_ratios(t, polarised, WINDOWS).items()
           if abs(v - 1) > 0.03}
    assert bad == {}


def test_polarisation_moves_the_secondary_bow_as_fresnel_says():
    """p = 3 carries R per polarisation twice over: per-interface averaging (RGB) gets it
    ~5 % low by the secondary bow (float64 geometric optics), and the table carries that."""
    from backends.mitsuba import sun_nee
    pol, rgb = _table(0.001, True), _table(0.001, False)
    edges = np.linspace(0, math.pi, sun_nee.BINS + 1)
    m = (edges[:-1] >= math.radians(120)) & (edges[1:] <= math.radians(128) + 1e-9)
    go_ratio = (so.geometric_optics(edges, 3, N, True)[m].sum()
                / so.geometric_optics(edges, 3, N, False)[m].sum())
    table_ratio = pol.intensity[3].sum((0, 1))[m].sum() / rgb.intensity[3].sum((0, 1))[m].sum()
    assert go_ratio > 1.03                                     # it matters ...
    assert table_ratio == pytest.approx(go_ratio, rel=0.01)    # ... and the table carries it


# --- against brute force: the same scenes path traced --------------------------------------------

RES = 40
FOV = 2.0
DIST = 2.0
SUN_DEG = 2.0      # a wide sun: its glints cover pixels, so the brute force converges in seconds


def _scene(theta_deg, shadowed=False):
    """Two resolved droplets (radius 6 and 10 px) under a 2-degree sun at scattering angle theta
    toward the camera, black sky; `shadowed`: a black box between the sun and the small one
    (so no glint of the large one is seen through or in a shadowed droplet: those paths are
    the path tracer's, heavy-tailed in both estimates); `shadowed = "cut"`: instead a thin
    black slab through the small one's centre, across the camera's axis (the droplet crosses
    an occluder: the light whose path inside it meets the slab is gone)."""
    px = 0.5 * RES / math.tan(math.radians(FOV) / 2)
    r = np.array([6.0, 10.0]) * DIST / px
    c = np.array([[0.0, -12.0, 0.0], [0.0, 10.0, 0.0]]) * DIST / px   # apart across the sun
    th = math.radians(theta_deg)
    u = np.array([math.sin(th), 0.0, math.cos(th)])        # the light travels along u
    occ = ()
    black = Checker(a=(0.0, 0.0, 0.0), b=(0.0, 0.0, 0.0))
    if shadowed == "cut":
        occ = (Box(center=tuple(c[0]), size=(2.4 * r[0], 2.4 * r[0], 0.1 * r[0]), texture=black),)
    elif shadowed:
        centre = c[0] - u * 0.08
        occ = (Box(center=tuple(centre), size=(0.028, 0.028, 0.028), texture=black),)
    cam = Camera(position=(0.0, 0.0, DIST), target=(0.0, 0.0, 0.0), fov_y_deg=FOV,
                 resolution=(RES, RES), near=0.01)
    return Scene("sun-bf", cam, Droplets(c, r), occluders=occ,
                 sun=Sun(direction=tuple(u), irradiance=(1.0, 1.0, 1.0),
                         angular_radius_deg=SUN_DEG),
                 environment=Environment(type="none"),
                 material=Material(roughness=0.1, absorption=(2.0, 1.0, 0.5)))


def _discs(scene, grow=1.25):
    """(droplets, H, W) bool: each droplet's pixels within `grow` radii of its centre."""
    pix = scene.camera.project(scene.droplets.centers)
    rpx = scene.droplets.radii * scene.camera.px_scale / pix[:, 2]
    y, x = np.mgrid[:RES, :RES] + 0.5
    return np.array([(x - px) ** 2 + (y - py) ** 2 <= (grow * r) ** 2
                     for (px, py, _), r in zip(pix, rpx)])


def _droplet_light(img, scene):
    """Each droplet's light: its image within 1.25 radii of its projected centre."""
    lum = img.sum(-1)
    return np.array([lum[d].sum() for d in _discs(scene)])


def _render(scene, reads=None, seeds=None, **st):
    """reads: (H, W) the pixels a brute force is read at, which get its spp (the rest 1/64 of
    it: focus.py, each pixel's estimate unbiased) instead of the GT's focus region (12 px
    around each droplet, here nearly the frame): a third less time. seeds: a list of images,
    one per seed, after one prepare."""
    from backends.mitsuba.backend import MitsubaBackend
    b = MitsubaBackend()
    st = b.settings({"coverage_spp": 0, "geometry": "exact", **st,
                     **({"outside_share": 1 / 64} if reads is not None else {})})
    b.prepare(scene, st)
    if reads is not None:
        b.near = reads
    try:
        if seeds is None:
            return b.render().image
        out = []
        for k in seeds:
            b.reseed(scene, {**st, "seed": k})
            out.append(b.render().image)
        return out
    finally:
        b.close()


def _nee_in_subprocess(theta, shadowed, fault):
    """sun = nee with a planted fault (DROPBENCH_SUN_FAULT) in a process of its own."""
    code = ("import json, sys; sys.path.insert(0, '.');"
            "from tests.test_sun_nee import _scene, _nee;"
            f"s = _scene({theta}, {shadowed!r});"
            "print(json.dumps(_nee(s).tolist()))")
    env = {**os.environ, "DROPBENCH_SUN_FAULT": fault}
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env,
                       cwd=os.path.dirname(os.path.dirname(__file__)))
    assert p.returncode == 0, p.stderr[-2000:]
    return np.array(json.loads(p.stdout.strip().splitlines()[-1]))


NEE_SEEDS = 4      # the estimator's own noise (its path-traced part) enters the interval


def _nee(scene):
    """(NEE_SEEDS, droplets): each droplet's light, sun = nee at 64 spp, one row per seed."""
    return np.array([_droplet_light(img, scene) for img in
                     _render(scene, seeds=range(NEE_SEEDS), sun="nee", spp=64,
                             sun_polarisation="rgb")])


def _agrees(nee, runs):
    """nee: one estimate per row (seeds), runs: the brute force's. Their means within 3 % of
    the brute force's, or inside the 95 % interval of the difference of the two means (seeds;
    a single estimate adds no variance), or both below 1 % of the frame's brightest droplet (a
    shadowed one)."""
    runs, nee = np.asarray(runs), np.atleast_2d(nee)
    mean = runs.mean(0)
    var = runs.var(0, ddof=1) / len(runs)
    if len(nee) > 1:
        var = var + nee.var(0, ddof=1) / len(nee)
    tol = np.maximum(np.maximum(0.03 * mean, 1.96 * np.sqrt(var)), 0.01 * mean.max())
    return np.abs(nee.mean(0) - mean) <= tol, mean


# scattering angles: p = 1 dominates at 40, p = 0 at 100, the primary bow at 142; the
# shadowed droplet tests visibility toward the sun, the cut one visibility inside it
CASES = [(40.0, False), (100.0, True), (142.0, False), (60.0, "cut")]


@pytest.fixture(scope="module")
def brute_force():
    out = {}
    for theta, shadowed in CASES:
        s = _scene(theta, shadowed)
        out[theta] = [_droplet_light(img, s) for img in
                      _render(s, _discs(s, 1.5).any(axis=0), seeds=range(6), sun="pathtraced",
                              spp=4096)]
    return out


@pytest.mark.parametrize("theta,shadowed", CASES)
def test_nee_agrees_with_brute_force_per_droplet(theta, shadowed, brute_force):
    s = _scene(theta, shadowed)
    nee = _nee(s)
    ok, mean = _agrees(nee, brute_force[theta])
    assert ok.all(), (nee, mean)
    if shadowed == "cut":                         # the slab does take most of its light
        whole = _scene(theta)
        assert mean[0] < 0.5 * _droplet_light(_render(whole, sun="nee", spp=16), whole)[0]
    elif shadowed:
        assert mean[0] < 0.01 * mean[1]           # the box does shadow it


@pytest.mark.parametrize("fault,theta,shadowed", [("fresnel", 100.0, True),
                                                  ("order1", 40.0, False),
                                                  ("visibility", 100.0, True)])
def test_a_planted_fault_fails_the_brute_force_check(fault, theta, shadowed, brute_force):
    ok, _ = _agrees(_nee_in_subprocess(theta, shadowed, fault), brute_force[theta])
    assert not ok.all()


def test_droplets_of_ior_near_one_seen_against_the_sun_agree_with_brute_force():
    """hard-cases:ior-low (ior 1.01): nearly transparent droplets, so a path through one sees
    the sun through the next only within the sun's disc of straight ahead. Read in one
    dimension, the far field's near field was 24 % too bright there (sun_nee.near_field).
    The droplet region's light against brute force (4 x 1024 spp)."""
    from backends.mitsuba.backend import MitsubaBackend
    from scenes import io
    scene = io.scene_from_arg("hard-cases:ior-low", None, 0, (64, 36))

    def frames(n, **st):
        b = MitsubaBackend()
        b.prepare(scene, b.settings({"coverage_spp": 0, "geometry": "exact",
                                     "sun_rays": 1 << 16, **st}))
        try:
            return [b.render().image for _ in range(n)], b.render_coverage(16)
        finally:
            b.close()
    bf, cov = frames(4, sun="pathtraced", spp=1024)
    (nee,), _ = frames(1, sun="nee", spp=256)
    w = np.clip(cov, 0, 1)[..., None]
    assert w.sum() > 50                                       # droplets cover pixels
    light = lambda img: float((img * w).sum() / w.sum())      # noqa: E731
    ok, mean = _agrees(np.array([light(nee)]), [[light(f)] for f in bf])
    assert ok.all(), (light(nee), mean)


LENS_PX = 15        # the lens droplet's radius in pixels
LENS_RAYS = 1 << 19  # its table: roughness 0.2 is smooth, a quarter of the rays will do


def _lens_scene():
    """A glint seen only in another droplet: a 15 px droplet (the lens) in a black box's
    shadow, and 400 small ones (1-2 px) lit around it, 3-6 lens radii away (none in front of
    it). All the lens's light is the sun through a droplet its paths enter after it: that
    estimator (sun_nee.FarField) against brute force. Roughness 0.2 and a 2-degree sun, so
    the brute force converges in seconds."""
    px = 0.5 * RES / math.tan(math.radians(FOV) / 2)
    ra = LENS_PX * DIST / px
    rng = np.random.default_rng(1)
    d = rng.normal(size=(1600, 3))
    c = d / np.linalg.norm(d, axis=1, keepdims=True) * rng.uniform(3, 6, (1600, 1)) * ra
    c = c[~((c[:, 2] > 0) & (np.linalg.norm(c[:, :2], axis=1) < 1.5 * ra))][:400]
    th = math.radians(60.0)
    u = np.array([math.sin(th), 0.0, math.cos(th)])
    black = Checker(a=(0.0, 0.0, 0.0), b=(0.0, 0.0, 0.0))
    box = Box(center=tuple(-u * 8 * ra), size=(2.4 * ra,) * 3, texture=black)
    cam = Camera(position=(0.0, 0.0, DIST), target=(0.0, 0.0, 0.0), fov_y_deg=FOV,
                 resolution=(RES, RES), near=0.01)
    return Scene("sun-lens", cam, Droplets(np.vstack([[0.0, 0.0, 0.0], c]),
                                           np.concatenate([[ra], rng.uniform(0.06, 0.12, 400)
                                                           * ra])),
                 occluders=(box,), environment=Environment(type="none"),
                 sun=Sun(direction=tuple(u), irradiance=(1.0, 1.0, 1.0),
                         angular_radius_deg=SUN_DEG),
                 material=Material(roughness=0.2, absorption=(2.0, 1.0, 0.5)))


def _lens_disc(radius_px=0.98 * LENS_PX):
    y, x = np.mgrid[:RES, :RES] + 0.5
    return (x - RES / 2) ** 2 + (y - RES / 2) ** 2 <= radius_px ** 2


def _lens_light(img):
    return img.sum(-1)[_lens_disc()].sum()


@pytest.fixture(scope="module")
def lens_brute_force():
    s, reads = _lens_scene(), _lens_disc(LENS_PX + 1)
    return [[_lens_light(img)] for img in
            _render(s, reads, seeds=range(8), sun="pathtraced", spp=4096)]


def test_a_glint_seen_in_another_droplet_agrees_with_brute_force(lens_brute_force):
    s = _lens_scene()
    nee = _lens_light(_render(s, _lens_disc(LENS_PX + 1), sun="nee", spp=512,
                              sun_polarisation="rgb",
                              sun_rays=LENS_RAYS))
    ok, mean = _agrees(np.array([nee]), lens_brute_force)
    assert ok.all(), (nee, mean)


@pytest.mark.parametrize("fault", ["order1", "visibility", "nearfield"])
def test_a_planted_fault_fails_the_lens_check(fault, lens_brute_force, monkeypatch):
    # read when the backend prepares (its table's cache key too): in process, no new table
    monkeypatch.setenv("DROPBENCH_SUN_FAULT", fault)
    nee = _lens_light(_render(_lens_scene(), _lens_disc(LENS_PX + 1), sun="nee", spp=512,
                              sun_polarisation="rgb",
                               sun_rays=LENS_RAYS))
    ok, _ = _agrees(np.array([nee]), lens_brute_force)
    assert not ok.all()


def test_without_the_sun_nee_is_todays_gt():
    """Sun irradiance 0: the estimator has nothing to do, the image is the path tracer's."""
    import dataclasses
    s = _scene(60.0)
    s = dataclasses.replace(s, sun=dataclasses.replace(s.sun, irradiance=(0.0, 0.0, 0.0)),
                            environment=Environment(type="sky"))
    a = _render(s, sun="nee", spp=16, seed=3)
    b = _render(s, sun="pathtraced", spp=16, seed=3)
    assert a.max() > 0 and np.array_equal(a, b)


@pytest.mark.parametrize("to_sun,deg", [((0.3, 0.8, 0.5), 0.5),     # the default's texels
                                         ((0.0, 0.3, -1.0), 0.5),    # on the u = 0 seam
                                         ((0.02, 1.0, 0.0), 2.0),    # at the pole
                                         ((-0.5, 0.4, 0.2), 0.1)])   # the finest map
def test_the_sun_disc_is_an_envmap_of_the_disc_alone_to_the_bit(to_sun, deg):
    """environment.SunDisc, which the estimator subtracts from the environment's radiance,
    against Mitsuba's envmap emitter of sun_envmap(sky=False): equal to the bit toward
    directions around the disc and over the sphere, and for the environment's own direction
    samples (uv from its warp)."""
    import dataclasses
    import drjit as dr
    from backends.mitsuba.environment import SunDisc, sun_envmap
    mi = mitsuba()
    u = np.asarray(to_sun) / np.linalg.norm(to_sun)
    s = _scene(60.0)
    s = dataclasses.replace(s, sun=Sun(direction=tuple(-u), irradiance=(1.0, 0.5, 0.2),
                                       angular_radius_deg=deg), environment=Environment("sky"))
    envmap = mi.load_dict({"type": "envmap", "bitmap": mi.Bitmap(sun_envmap(s, sky=False))})
    disc = SunDisc(mi, s)
    rng, n, r = np.random.default_rng(7), 200_000, math.radians(deg)
    a = np.cross(u, [0.6, 0.0, 0.8])
    a /= np.linalg.norm(a)
    b = np.cross(u, a)
    g, ph = rng.uniform(0, 1.6 * r, n), rng.uniform(0, 2 * math.pi, n)
    near = np.cos(g)[:, None] * u + np.sin(g)[:, None] * (np.cos(ph)[:, None] * a
                                                          + np.sin(ph)[:, None] * b)
    anywhere = rng.normal(size=(n, 3))
    for d in (near, anywhere / np.linalg.norm(anywhere, axis=1, keepdims=True)):
        si = dr.zeros(mi.SurfaceInteraction3f, n)
        si.wi = mi.Vector3f(*(-d.T.astype(np.float32)))
        want = np.array(envmap.eval(si))
        assert np.array_equal(np.array(disc.eval(si)), want)
        if d is near:                                      # the disc is looked at
            assert (want > 0).any(axis=0).mean() > 0.3
    full = mi.load_dict({"type": "envmap", "bitmap": mi.Bitmap(sun_envmap(s))})
    it = dr.zeros(mi.Interaction3f, n)
    ds, _ = full.sample_direction(it, mi.Point2f(*rng.random((2, n)).astype(np.float32)), True)
    want = np.array(envmap.eval_direction(it, ds, True))
    assert (want > 0).any() and np.array_equal(np.array(disc.eval_direction(it, ds)), want)


@pytest.mark.parametrize("case", ["close-corner", "subpixel-far", "crossing", "grazing-sun",
                                  "ior-low", "ior-high", "near-plane"])
def test_every_hard_case_renders_with_the_estimator(case):
    from backends.mitsuba.backend import MitsubaBackend
    from scenes import io
    scene = io.scene_from_arg(f"hard-cases:{case}", None, None, (48, 27))
    b = MitsubaBackend()
    b.prepare(scene, b.settings({"spp": 4, "coverage_spp": 0, "sun_rays": 1 << 16}))
    try:
        img = b.render().image
    finally:
        b.close()
    assert np.isfinite(img).all() and img.min() >= 0
    if max(scene.sun.irradiance) > 0 and scene.count:
        assert b.counts["sun_orders"] >= 3 and b.counts["sun_glints"] >= 0


@pytest.mark.parametrize("sun,words", [("nee", "found per order (sun = nee)"),
                                       ("pathtraced", "met by chance (sun = pathtraced)")])
def test_the_run_names_its_estimator_in_results_and_report(sun, words, tmp_path):
    """The default, and `--gt-set sun=pathtraced` through the CLI: results.csv's gt.sun and
    the report's ground-truth paragraph say which estimator made the reference."""
    import csv
    args = ["--quiet", "run", "cloud", "--particles", "50", "--resolution", "32x18",
            "--backend", "gl-impostor", "--gt-spp", "4", "--no-ablation", *SMALL_SUN_TABLE,
            "--results", str(tmp_path), "--name", "r"]
    if sun == "pathtraced":
        args += ["--gt-set", "sun=pathtraced"]
    p = subprocess.run([sys.executable, "-m", "harness.cli", *args], capture_output=True,
                       text=True, cwd=os.path.dirname(os.path.dirname(__file__)))
    assert p.returncode == 0, p.stderr[-2000:]
    rows = list(csv.DictReader(open(tmp_path / "r" / "results.csv")))
    assert {r["gt.sun"] for r in rows} == {sun}
    assert words in (tmp_path / "r" / "report.html").read_text()
