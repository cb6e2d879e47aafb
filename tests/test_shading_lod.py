"""Shading level of detail (shade_lod_px): the sun table is the full model's own average over
a droplet's disc (baked by the real shaders on the GL device), droplets are split by their
projected radius, and the images stay finite and unchanged above the threshold."""
import numpy as np
import pytest

from backends.gl.lod import projected_radius_px
from backends.gl_impostor import GLImpostorBackend
from backends.gl_tess import GLTessBackend
from scenes import Camera, Droplets, Environment, Material, Scene, Sun
from scenes.generators import HARD_CASES, generate
from tests.gl_helpers import render

pytestmark = pytest.mark.gl


def _big_droplet(sun_dir):
    """One droplet ~95 px in radius (about 28,000 pixels: the reference average over its
    disc) seen almost orthographically, lit by the sun only."""
    cam = Camera(position=(0, 0, 12), target=(0, 0, 0), resolution=(240, 240), fov_y_deg=3.5)
    return Scene("big", cam, Droplets([(0.0, 0.0, 0.0)], [0.35]), sun=Sun(direction=sun_dir),
                 environment=Environment(type="none"), material=Material())


@pytest.mark.parametrize("backend", [GLImpostorBackend, GLTessBackend])
@pytest.mark.parametrize("sun_dir", [(0.0, -1.0, 0.2), (0.3, -0.8, -0.5), (0.6, 0.2, 0.7),
                                     (0.2, 0.3, -0.9)])
def test_the_sun_table_is_the_full_models_disc_average(backend, sun_dir):
    """Full model at every pixel of a big droplet, averaged over its disc, against the
    table every pixel of the same droplet reads with shade_lod_px above its radius.
    Measured 2.3-4.4 % apart here: the table's linear interpolation between 64 angles and
    the reference's own perspective (its view direction varies by +-1.7 degrees over the
    disc, against lobes of ~0.6 degrees); a wrong angle convention, radius bin or missing
    term is off by far more."""
    scene = _big_droplet(sun_dir)
    r = projected_radius_px(scene)[0]
    assert r > 80
    # supersampled: the rim, where Fresnel reflection peaks, counts by its area (black
    # background, so a pixel's value is coverage x the droplet's radiance there)
    full = render(scene, backend=backend, supersample=4)
    lod = render(scene, backend=backend, shade_lod_px=r * 1.5)
    ((group, n),) = lod.counts["groups"].items()
    assert group.endswith("-lod") and n == 1
    assert full.coverage.sum() > 20000
    a = full.image.sum((0, 1)) / full.coverage.sum()
    b = lod.image.sum((0, 1)) / lod.coverage.sum()
    assert np.all(a > 1e-3), a
    np.testing.assert_allclose(b, a, rtol=0.05)
    # the table gives one value per droplet: flat over the disc
    inside = lod.coverage > 0.99
    assert np.ptp(lod.image[inside], axis=0).max() <= 1e-5


def test_droplets_are_split_by_projected_radius_and_the_rest_is_unchanged():
    scene = generate("tire-spray", 3000, 4, resolution=(320, 180), params={"radius_mm": 8})
    px = projected_radius_px(scene)
    thr = float(np.median(px))
    full = render(scene, backend=GLImpostorBackend)
    lod = render(scene, backend=GLImpostorBackend, shade_lod_px=thr)
    small = int((px < thr).sum())
    assert lod.counts["groups"] == {"sprites": 3000 - small, "sprites-lod": small}
    assert 1000 < small < 2000
    assert "SUN_TABLE" in lod.extra["defines"] and "SUN_TABLE" not in full.extra["defines"]
    # the same pixels are covered (the samples passing the depth test depend on the draw
    # order, which the split changes); a pixel whose front droplet is above the threshold
    # is shaded exactly as before
    assert np.abs(lod.coverage - full.coverage).max() <= 1e-6
    same = np.abs(lod.image - full.image).max(-1) <= 1e-6
    assert same.mean() > 0.5
    # and the droplet region's mean radiance stays within a few per cent
    m = full.coverage > 0.5
    np.testing.assert_allclose(lod.image[m].mean(0), full.image[m].mean(0), rtol=0.05)


@pytest.mark.parametrize("case", HARD_CASES)
def test_hard_cases_finite_with_the_level_of_detail(case):
    scene = generate("hard-cases", 40, 0, params={"case": case})
    for backend in (GLImpostorBackend, GLTessBackend):
        fr = render(scene, backend=backend, shade_lod_px=1000, composite="transmit")
        assert np.isfinite(fr.image).all() and fr.image.min() >= 0, backend
