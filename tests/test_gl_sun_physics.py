"""GL's sun (sun_model = physical) against the physics of a sphere (#33): one water droplet
under the sun, black sky, the sun swept so the scattering angle toward the camera runs over
15-165 degrees; the droplet's light is its image summed (intensity per irradiance and
radius^2, no fitted scale) against float64 geometric optics by order (tests/sphere_optics.py,
nothing of dropbench's), sub-pixel (the level of detail's table, analytic coverage) and
resolved (each order's splat), both GL backends. Roughness 0.001: the GO limit of a sphere (at
the scene default 0.01 GGX's tails fill Alexander's dark band, in the GT too:
docs/measurements/gl-sun-phase.md)."""
import math

import numpy as np
import pytest

from backends.gl_impostor import GLImpostorBackend
from backends.gl_tess import GLTessBackend
from scenes import Camera, Droplets, Environment, Material, Scene, Sun
from tests import sphere_optics as so
from tests.gl_helpers import render

N, R, DIST, RES, SUN_DEG = 1.333, 4e-3, 2.0, 64, 0.5
BOWS = (129.1, 137.9)       # the secondary and primary bows (GO, water) under the 0.5 deg sun


def scene(theta_deg, r_px, rough=0.001):
    fov = 2 * math.degrees(math.atan(R / DIST * RES / (2 * r_px)))
    cam = Camera(position=(0, 0, DIST), target=(0, 0, 0), fov_y_deg=fov, resolution=(RES, RES),
                 near=0.01)
    th = math.radians(theta_deg)                   # the light travels at theta from +z
    return Scene("one", cam, Droplets([(0, 0, 0)], [R]),
                 material=Material(roughness=rough, absorption=(0, 0, 0)),
                 sun=Sun(direction=(math.sin(th), 0.0, math.cos(th)), irradiance=(1, 1, 1),
                         angular_radius_deg=SUN_DEG),
                 environment=Environment(type="none"))


def intensity(backend, theta_deg, r_px, **settings):
    """The droplet's image summed, as intensity / (irradiance r^2): each pixel's radiance
    times its area on the droplet's plane."""
    s = scene(theta_deg, r_px, settings.pop("rough", 0.001))
    cov = {"coverage": "analytic"} if r_px < 2 else {}
    img = render(s, backend=backend, **cov, **settings).image
    px = DIST * 2 * math.tan(math.radians(s.camera.fov_y_deg) / 2) / RES
    return float(img.mean(-1).sum()) * px * px / (R * R)


def bounds(theta_deg):
    """The issue's band: 0.85-1.18 of geometric optics, 0.7-1.4 within 3 degrees of a bow."""
    near_bow = min(abs(theta_deg - b) for b in BOWS) <= 3
    return (0.7, 1.4) if near_bow else (0.85, 1.18)


ANGLES = (20, 40, 60, 80, 100, 120, 141, 160)


@pytest.fixture(scope="module")
def physics():
    go = so.geometric_optics_disc(np.radians(ANGLES), N, math.radians(SUN_DEG))
    return dict(zip(ANGLES, go))


@pytest.mark.parametrize("backend", [GLTessBackend, GLImpostorBackend])
@pytest.mark.parametrize("r_px", [0.5, 6.0])
def test_a_droplet_scatters_the_sun_as_a_sphere_does(backend, r_px, physics):
    ratios = {a: intensity(backend, a, r_px) / physics[a] for a in ANGLES}
    bad = {a: round(v, 3) for a, v in ratios.items()
           if not bounds(a)[0] <= v <= bounds(a)[1]}
    assert not bad, ratios


@pytest.mark.parametrize("r_px", [0.5, 6.0])
def test_a_dropped_order_fails_the_physics_check(r_px, physics, monkeypatch):
    """The same check with p = 1 left out of the traced table (DROPBENCH_GL_SUN_FAULT): at
    40 degrees it carries 94 % of the light."""
    from backends.gl import sun_phase
    monkeypatch.setenv(sun_phase.FAULT, "order1")
    monkeypatch.setattr(sun_phase, "RAYS", 1 << 17)     # a small trace: the fault is large
    v = intensity(GLTessBackend, 40, r_px) / physics[40]
    assert not bounds(40)[0] <= v <= bounds(40)[1], v


def test_the_papers_model_stays_selectable_and_is_not_the_physics(physics):
    """sun_model = paper keeps the paper's lobes: at 60 degrees (resolved) they are far from
    the sphere's light (measured 4.2x on a sub-pixel droplet by #33's author)."""
    paper = intensity(GLTessBackend, 60, 6.0, sun_model="paper") / physics[60]
    phys = intensity(GLTessBackend, 60, 6.0) / physics[60]
    assert not 0.85 <= paper <= 1.18 and 0.85 <= phys <= 1.18, (paper, phys)


@pytest.mark.parametrize("chi_r", [0.5, 2.0, 7.0])
def test_the_tables_absorption_is_a_spheres(chi_r):
    """The table's absorption (applied from each order's chord lengths, not traced per
    radius) against geometric optics with exp(-chi r 2 p cos r') per order: the table of a
    droplet of radius R with chi = chi_r / R, at angles where p = 0 (100 deg), p = 1 (40) and
    p = 2 (150) lead."""
    from backends.gl import sun_phase
    t = sun_phase.cached(N, 0.001, math.radians(SUN_DEG), [R], [chi_r / R] * 3)
    angles = (40, 100, 150)
    want = so.geometric_optics_disc(np.radians(angles), N, math.radians(SUN_DEG), absorb=chi_r)
    for a, w in zip(angles, want):
        j = int((180 - a) / 180 * t.angles)               # the table is over 180 - theta
        assert abs(t.total[0, j, 0] * math.pi / w - 1) < 0.05, (a, t.total[0, j, 0], w)
