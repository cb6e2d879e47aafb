"""local_env on the GL device: a droplet in front of a uniformly coloured wall refracts the
wall's colour with `screen` (the opaque scene traced in screen space), `probe` (a cube map
of the opaque scene from the droplets' centroid), `probe+screen` and `trace` (the
occluders' triangles, tests/test_occluder_trace.py); with the paper's cubemap it refracts the
sky. No NaN/Inf over the hard cases with every setting."""
import dataclasses as dc

import numpy as np
import pytest

from backends.gl_impostor import GLImpostorBackend
from backends.gl_tess import GLTessBackend
from scenes import Camera, Environment
from scenes.generators import HARD_CASES, generate
from scenes.model import Checker, Plane
from tests.gl_helpers import render, single

pytestmark = pytest.mark.gl
BACKENDS = [GLTessBackend, GLImpostorBackend]
RED = (0.9, 0.05, 0.05)


def _droplet_before_a_wall():
    cam = Camera(position=(0, 0, 3), target=(0, 0, 0), resolution=(160, 120), fov_y_deg=30)
    wall = Plane(center=(0, 0, -2), normal=(0, 0, 1), size=(12, 12),
                 texture=Checker(a=RED, b=RED, cells=(1, 1)))
    sc = single((0.0, 0.0, 0.0), 0.4, cam=cam, ior=1.33, absorption=(0, 0, 0))
    return dc.replace(sc, occluders=(wall,), environment=Environment(type="sky"))


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("local", ["screen", "probe", "probe+screen", "trace"])
def test_a_droplet_refracts_the_wall_behind_it(backend, local):
    sc = _droplet_before_a_wall()
    h, w = sc.camera.resolution[1], sc.camera.resolution[0]
    centre = (slice(h // 2 - 3, h // 2 + 3), slice(w // 2 - 3, w // 2 + 3))
    seen = render(sc, backend=backend, local_env=local).image[centre].mean(axis=(0, 1))
    cube = render(sc, backend=backend, local_env="cubemap").image[centre].mean(axis=(0, 1))
    # refraction carries most of the centre's light: red through the wall, blue-ish sky without
    assert seen[0] > 4 * seen[2] and seen[0] > 0.5 * RED[0]
    assert cube[2] > cube[0]


@pytest.mark.parametrize("backend", BACKENDS)
def test_screen_trace_falls_back_to_the_sky_where_nothing_is_behind(backend):
    sc = dc.replace(_droplet_before_a_wall(), occluders=())
    a = render(sc, backend=backend, local_env="screen").image
    b = render(sc, backend=backend, local_env="cubemap").image
    assert np.abs(a - b).max() < 1e-5
    # the probe of a scene without occluders is the sky again, at 128 px a face
    c = render(sc, backend=backend, local_env="probe").image
    assert np.abs(c - b).mean() < 2e-3 and np.abs(c - b).max() < 0.05


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("case", HARD_CASES)
def test_hard_cases_stay_finite_with_every_setting(backend, case):
    scene = generate("hard-cases", seed=0, resolution=(96, 54), params={"case": case})
    for coverage in ("raster", "analytic"):
        for composite in ("opaque", "transmit"):
            for local in ("probe+screen", "trace"):
                # both depth orders, without doubling the renders: the A-buffer with trace
                order = "abuffer" if local == "trace" else "peel"
                fr = render(scene, backend=backend, local_env=local, coverage=coverage,
                            composite=composite, probe_size=32, sun_shadow="occluders",
                            depth_order=order)
                assert np.isfinite(fr.image).all(), (coverage, composite, local)
