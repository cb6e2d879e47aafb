"""Shading level of detail (shade_lod_px): the sun table and the environment table are the
full model's own averages over a droplet's disc (baked by the real shaders on the GL device),
droplets are split by their projected radius, and the images stay finite and unchanged above
the threshold."""
import functools

import numpy as np
import pytest

from backends.gl import create_context
from backends.gl.env_table import EnvTable
from backends.gl.lod import projected_radius_px
from backends.gl_impostor import GLImpostorBackend
from backends.gl_tess import GLTessBackend
from scenes import Camera, Droplets, Environment, Material, Scene, Sun
from scenes.model import Checker, Plane
from scenes.generators import HARD_CASES, generate
from harness.regress.numerics import ref_fresnel
from tests.gl_helpers import render
from tests.reference_model import Model, disc_average

pytestmark = pytest.mark.gl


def _big_droplet(sun_dir, sky=False, droplets=True, eye=(0, 0, 12)):
    """One droplet ~95 px in radius (about 28,000 pixels: the reference average over its
    disc) seen almost orthographically, lit by the sun only (sky: by the sky only)."""
    cam = Camera(position=eye, target=(0, 0, 0), resolution=(240, 240), fov_y_deg=3.5)
    d = Droplets([(0.0, 0.0, 0.0)], [0.35]) if droplets else Droplets(np.zeros((0, 3)), [])
    return Scene("big", cam, d, material=Material(),
                 sun=Sun(direction=sun_dir, irradiance=(0, 0, 0) if sky else (3.0, 2.9, 2.7)),
                 environment=Environment(type="sky" if sky else "none"))


@pytest.mark.parametrize("backend", [GLImpostorBackend, GLTessBackend])
@pytest.mark.parametrize("sun_dir", [(0.0, -1.0, 0.2), (0.3, -0.8, -0.5), (0.6, 0.2, 0.7),
                                     (0.2, 0.3, -0.9)])
@pytest.mark.parametrize("sun_model,rtol", [("physical", 0.01), ("paper", 0.05)])
def test_the_sun_table_is_the_full_models_disc_average(backend, sun_dir, sun_model, rtol):
    """The resolved droplet's sun at every pixel of a big droplet, averaged over its disc,
    against the table every pixel of the same droplet reads with shade_lod_px above its
    radius. physical: each order's splat against the orders' sum, measured within 0.4 % here
    (0.4 % is the raster's coverage; before the splat was evaluated where the pixel's ray
    crosses the droplet's plane, a splat near the centre or the limb was 5-6 % off). paper:
    measured 2.3-4.4 % apart here: the table's linear interpolation between 64 angles and
    the reference's own perspective (its view direction varies by +-1.7 degrees over the
    disc, against lobes of ~0.6 degrees). A wrong angle convention, radius bin or missing
    term is off by far more."""
    scene = _big_droplet(sun_dir)
    r = projected_radius_px(scene)[0]
    assert r > 80
    # supersampled: the rim, where Fresnel reflection peaks, counts by its area (black
    # background, so a pixel's value is coverage x the droplet's radiance there)
    full = render(scene, backend=backend, supersample=4, sun_model=sun_model)
    lod = render(scene, backend=backend, shade_lod_px=r * 1.5, sun_model=sun_model)
    ((group, n),) = lod.counts["groups"].items()
    assert group.endswith("-lod") and n == 1
    assert full.coverage.sum() > 20000
    a = full.image.sum((0, 1)) / full.coverage.sum()
    b = lod.image.sum((0, 1)) / lod.coverage.sum()
    assert np.all(a > 1e-3), a
    np.testing.assert_allclose(b, a, rtol=rtol)
    # the table gives one value per droplet: flat over the disc
    inside = lod.coverage > 0.99
    assert np.ptp(lod.image[inside], axis=0).max() <= 1e-5


@functools.lru_cache(maxsize=None)
def _disc_reference(view, composite, env_orders=1):
    """The float64 disc average of the big droplet seen from `view` (both backends' test)."""
    sc = _big_droplet((0, -1, 0), sky=True, eye=view)
    return disc_average(Model(sc, composite=composite, env_orders=env_orders),
                        -np.asarray(view), 0.35)


def _table_image(view, backend, composite, **st):
    """The big droplet drawn by the level of detail from `view`: the frame, its fully covered
    pixels and the sky behind them."""
    sc = _big_droplet((0, -1, 0), sky=True, eye=view)
    bare = _big_droplet((0, -1, 0), sky=True, droplets=False, eye=view)
    lod = render(sc, backend=backend, composite=composite,
                 shade_lod_px=projected_radius_px(sc)[0] * 1.5, **st)
    inside = lod.coverage > 0.99
    return lod, inside, render(bare, backend=backend, composite=composite).image[inside]


@pytest.mark.parametrize("backend", [GLImpostorBackend, GLTessBackend])
@pytest.mark.parametrize("composite", ["opaque", "transmit"])
@pytest.mark.parametrize("view", [(0, 0, 12), (3, 8, 8.5), (-6, -4, 9.5), (2, -11, 4)])
def test_the_environment_table_is_the_full_models_disc_average(backend, composite, view):
    """Sky only: a big droplet drawn by the per-droplet level of detail, from four
    directions, against the float64 model (tests/reference_model.py) averaged over its disc:
    opaque, every covered pixel is that average; transmit, it is the average colour plus
    the average transmittance times the sky behind the pixel. Measured within 0.14 % here
    (the x4-supersampled GL image itself comes out ~1 % low: its rim, where Fresnel
    reflection climbs to 1, is under-resolved); a wrong lat-long convention, a missing term
    or a transmittance from the wrong table is off by 10-100 %."""
    lod, inside, behind = _table_image(view, backend, composite)
    assert "DROPLET_FLAT" in lod.extra["defines"] and "SUN_TABLE" not in lod.extra["defines"]
    col, tr = _disc_reference(view, composite)
    assert inside.sum() > 20000
    want = col + tr * behind
    np.testing.assert_allclose(lod.image[inside], want, rtol=5e-3)
    if composite == "opaque":
        assert np.ptp(lod.image[inside], axis=0).max() <= 1e-5     # one value per droplet


@pytest.mark.parametrize("composite", ["opaque", "transmit"])
def test_the_environment_table_holds_the_internal_orders(composite):
    """env_orders = 3 baked into the table: the float64 disc average with the two internal
    reflections, and not the one without them."""
    view = (3, 8, 8.5)
    lod, inside, behind = _table_image(view, GLImpostorBackend, composite, env_orders=3)
    (col, tr), (col1, tr1) = (_disc_reference(view, composite, k) for k in (3, 1))
    np.testing.assert_allclose(lod.image[inside], col + tr * behind, rtol=5e-3)
    assert np.abs(lod.image[inside] - (col1 + tr1 * behind)).max() > 0.01 * col.max()


def test_the_transmittance_table_against_a_float64_quadrature():
    """The transmit composite's disc-averaged transmittance T(view)^2 exp(-chi chord) (it
    depends on the radius only: absorption), read from the baked table at each radius bin,
    against float64 Gauss-Legendre quadrature in u = rho^2."""
    ctx = create_context()
    try:
        m = Material()
        radii = [2e-4, 3e-3]
        t = EnvTable(ctx, {"HAS_ABSORPTION": True}, {"u_ior": m.ior, "u_chi": m.absorption},
                     radii)
        _, tr = t.read()
    finally:
        ctx.release()
    assert t.bins == 4 and np.ptp(tr, axis=1).max() <= 1e-6
    x, w = np.polynomial.legendre.leggauss(400)
    u = 0.5 * (x + 1)                                # rho^2 in (0, 1), weight 1/2
    ci = np.sqrt(1 - u)
    ct = np.sqrt(1 - u / m.ior ** 2)
    T, _ = ref_fresnel(ci, m.ior)
    for k, R in enumerate(np.geomspace(*radii, 4)):
        chord = 2 * R * ct
        ref = [0.5 * np.sum(w * T * T * np.exp(-chi * chord)) for chi in m.absorption]
        np.testing.assert_allclose(tr[k, 0], ref, rtol=2e-3)


def test_pixel_keeps_the_environment_per_pixel():
    """shade_lod_env = pixel keeps the per-pixel environment (no per-droplet shading); the
    default shades per droplet, with the cubemap and with the local scene."""
    scene = generate("tire-spray", 500, 4, resolution=(160, 90))
    for kw in ({}, {"local_env": "screen"}, {"local_env": "probe"}):
        on = render(scene, backend=GLImpostorBackend, shade_lod_px=1000, **kw)
        assert "DROPLET_FLAT" in on.extra["defines"], kw
    fr = render(scene, backend=GLImpostorBackend, shade_lod_px=1000, shade_lod_env="pixel")
    assert "DROPLET_FLAT" not in fr.extra["defines"] and "SUN_TABLE" in fr.extra["defines"]


def _before_a_wall(center, droplets=True):
    """A clear droplet (~35 px) in front of a red wall, seen almost orthographically, sky
    only (no sun)."""
    cam = Camera(position=(0, 0, 12), target=(0, 0, 0), resolution=(160, 120), fov_y_deg=5)
    wall = Plane(center=(0, 0, -2), normal=(0, 0, 1), size=(12, 12),
                 texture=Checker(a=(0.9, 0.05, 0.05), b=(0.9, 0.05, 0.05), cells=(1, 1)))
    d = Droplets([center], [0.3]) if droplets else Droplets(np.zeros((0, 3)), [])
    return Scene("wall", cam, d, material=Material(absorption=(0, 0, 0)), occluders=(wall,),
                 sun=Sun(irradiance=(0, 0, 0)), environment=Environment(type="sky"))


@pytest.mark.parametrize("backend", [GLImpostorBackend, GLTessBackend])
@pytest.mark.parametrize("local, tol", [("cubemap", 0.015), ("probe", 0.025),
                                        ("screen", 0.09), ("trace", 0.025)])
@pytest.mark.parametrize("center", [(0, 0, 0), (0.3, -0.2, 0.5)])
def test_the_local_scene_per_droplet_is_the_per_pixel_disc_average(backend, local, tol,
                                                                   center):
    """In front of a wall, the per-droplet value (the environment table plus the local
    scene's difference from it on 6 x 8 points) against the full model per pixel, x4
    supersampled, averaged over the disc (the wall behind subtracted where the droplet
    covers part of a pixel). Measured: cubemap 0.5-0.6 %, probe and trace 0.4-1.0 %,
    screen 1.0 % centred and 6.4 % off-centre, of the brightest channel (the screen trace's
    hits end where refracted rays leave the screen, a jump the 48 points resolve coarsely); with
    2 x 4 points the screen case was 16 % off in a wider view."""
    sc, bare = _before_a_wall(center), _before_a_wall(center, droplets=False)
    full = render(sc, backend=backend, supersample=4, local_env=local)
    behind = render(bare, backend=backend, supersample=4, local_env=local).image
    a = (full.image - (1 - full.coverage[..., None]) * behind).sum((0, 1)) / full.coverage.sum()
    lod = render(sc, backend=backend, local_env=local,
                 shade_lod_px=2 * projected_radius_px(sc)[0])
    inside = lod.coverage > 0.99
    assert inside.sum() > 2000 and "DROPLET_FLAT" in lod.extra["defines"]
    b = lod.image[inside]
    assert np.ptp(b, axis=0).max() <= 1e-5                    # one value per droplet
    assert np.abs(b[0] - a).max() <= tol * a.max(), (b[0], a)
    # it sees the red wall (off-centre, the screen trace loses much of it off the screen);
    # with the cubemap, the sky (red below blue)
    assert (b[0][0] > 1.2 * b[0][2]) == (local != "cubemap"), b[0]


@pytest.mark.parametrize("case", HARD_CASES)
def test_hard_cases_finite_with_the_level_of_detail(case):
    scene = generate("hard-cases", 40, 0, params={"case": case})
    for backend in (GLImpostorBackend, GLTessBackend):
        for env in ("table", "pixel"):
            fr = render(scene, backend=backend, shade_lod_px=1000, composite="transmit",
                        shade_lod_env=env)
            assert np.isfinite(fr.image).all() and fr.image.min() >= 0, (backend, env)


def test_a_second_prepare_reuses_the_baked_tables_and_a_new_sky_bakes_again(monkeypatch):
    """backends/gl/bake_cache.py: the same material, sun and environment upload the tables
    baked before (no compute shader runs: bit-identical images); another sky is a new bake."""
    import dataclasses as dc
    from backends.gl import bake_cache
    scene = generate("tire-spray", 300, 2, resolution=(160, 90))
    bake_cache.clear()
    first = render(scene, backend=GLImpostorBackend, shade_lod_px=1000, interdroplet="medium")
    baked = []

    def counting(real):
        def compute(ctx, name, defines=None):
            baked.append(name)
            return real(ctx, name, defines)
        return compute
    monkeypatch.setattr(bake_cache, "compute", counting(bake_cache.compute))   # every table bake
    again = render(scene, backend=GLImpostorBackend, shade_lod_px=1000, interdroplet="medium")
    assert baked == [] and np.array_equal(again.image, first.image)
    sky = dc.replace(scene.environment, zenith=(0.6, 0.3, 0.2))
    other = render(dc.replace(scene, environment=sky), backend=GLImpostorBackend,
                   shade_lod_px=1000, interdroplet="medium")
    # the environment table and both of the medium's (which read it) bake again; the sun
    # table does not read the environment
    assert sorted(baked) == ["env_table.comp"] * 3, baked
    assert not np.array_equal(other.image, first.image)
