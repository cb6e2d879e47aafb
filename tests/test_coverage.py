"""coverage = analytic on the GL device: each droplet adds the exact area of its projected
disc to the pixels it meets (float64 references: the area pi r^2 of a disc on the axis, and
64 x 64 point samples per pixel of the exact silhouette cone off the axis)."""
import math

import numpy as np
import pytest

from backends.gl_impostor import GLImpostorBackend
from backends.gl_tess import GLTessBackend
from scenes import Camera
from scenes.generators import HARD_CASES, generate
from tests.gl_helpers import render, single

pytestmark = pytest.mark.gl
BACKENDS = [GLTessBackend, GLImpostorBackend]
CAM = dict(position=(0, 0, 3), target=(0, 0, 0), resolution=(160, 120))


def _droplet(r_px, at=(0.0, 0.0)):
    """One droplet whose silhouette on the axis has radius r_px pixels."""
    cam = Camera(**CAM)
    D = math.dist(CAM["position"], (*at, 0.0))
    t = r_px / cam.px_scale                              # tan of the silhouette half-angle
    return single((*at, 0.0), D * t / math.sqrt(1 + t * t), cam=cam)


def sampled_coverage(scene, n=64):
    """Fraction of each pixel inside droplet 0's silhouette cone, n x n point samples."""
    cam = scene.camera
    C, R = scene.droplets.centers[0].astype(np.float64), float(scene.droplets.radii[0])
    eye = np.asarray(cam.position, np.float64)
    D = np.linalg.norm(C - eye)
    axis, cos_rho = (C - eye) / D, math.sqrt(1 - (R / D) ** 2)
    cx, cy, _ = cam.project(C[None])[0]
    reach = cam.px_scale * R / D * 1.5 + 3
    w, h = cam.resolution
    out = np.zeros((h, w))
    s = (np.arange(n) + 0.5) / n
    for py in range(max(int(cy - reach), 0), min(int(cy + reach) + 1, h)):
        for px in range(max(int(cx - reach), 0), min(int(cx + reach) + 1, w)):
            X, Y = np.meshgrid(px + s, py + s)
            out[py, px] = (cam.pixel_rays(X, Y) @ axis > cos_rho).mean()
    return out


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("r_px", [0.2, 0.5, 1, 3])
def test_a_droplet_adds_its_exact_area(backend, r_px):
    fr = render(_droplet(r_px), backend=backend, coverage="analytic")
    area = float(fr.coverage.sum())
    assert area == pytest.approx(math.pi * r_px ** 2, rel=0.02)
    raster = render(_droplet(r_px), backend=backend).coverage.sum()
    if r_px < 0.5:
        assert raster in (0, 1)                          # what raster makes of it: 0 or 1 px


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("r_px,at", [(0.3, (0.37, -0.21)), (1.5, (1.1, 0.6)), (6, (-0.9, 0.4))])
def test_off_axis_coverage_matches_the_silhouette_per_pixel(backend, r_px, at):
    scene = _droplet(r_px, at)
    got = render(scene, backend=backend, coverage="analytic").coverage
    want = sampled_coverage(scene)
    assert got.sum() == pytest.approx(want.sum(), rel=0.02)
    assert np.abs(got - want).max() < 0.02              # 64 x 64 samples: +-1/64 at an edge


@pytest.mark.parametrize("backend", BACKENDS)
def test_partial_coverage_shows_the_droplet_behind(backend):
    """A sub-pixel droplet in front of a large one: the rest of the pixel is the large
    droplet's (the second peel layer), not the sky."""
    cam = Camera(**CAM)
    from scenes import Droplets
    import dataclasses as dc
    big = single((0.0, 0.0, -1.0), 0.3, cam=cam)
    tiny_r = 0.3 * 2 / cam.px_scale                       # ~0.3 px at distance 2
    both = dc.replace(big, droplets=Droplets([[0.0, 0.0, 1.0], [0.0, 0.0, -1.0]],
                                             [tiny_r, 0.3]))
    one = render(big, backend=backend, coverage="analytic", peel_layers=1)
    two = render(both, backend=backend, coverage="analytic", peel_layers=4)
    assert two.counts["layers_used"] >= 2
    h, w = cam.resolution[1], cam.resolution[0]
    centre = (slice(h // 2 - 1, h // 2 + 1), slice(w // 2 - 1, w // 2 + 1))
    assert two.coverage[centre].min() > 0.999            # the big one fills the rest
    near = np.abs(two.image - one.image).max(axis=-1)
    assert near.max() > 0 and (near > 1e-6).sum() <= 4   # the tiny one changes <= 2x2 pixels


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("case", HARD_CASES)
def test_hard_cases_stay_finite(backend, case):
    scene = generate("hard-cases", seed=0, resolution=(96, 54), params={"case": case})
    for composite in ("opaque", "transmit"):
        for order in ("peel", "abuffer"):
            fr = render(scene, backend=backend, coverage="analytic", composite=composite,
                        depth_order=order)
            assert np.isfinite(fr.image).all() and np.isfinite(fr.coverage).all(), composite
            assert fr.coverage.min() >= 0 and fr.coverage.max() <= 1 + 1e-6


@pytest.mark.parametrize("backend", BACKENDS)
def test_more_shading_samples_approach_the_supersampled_pixel(backend):
    """A droplet of 1.5 px: its pixels' colour with 4 and 9 shading points of the covered
    part is closer to raster supersampling x8 (64 samples a pixel) than with the centroid.
    Without the sun: its glint is narrower than any of these rules resolve (one of 4 points
    caught it once here and put 2.7 in a pixel whose 64-sample mean is 0.26). Per pixel
    (shade_lod_px=0): the level of detail shades such a droplet once."""
    import dataclasses as dc
    from scenes import Sun
    scene = dc.replace(_droplet(1.5, (0.2, 0.1)), sun=Sun(irradiance=(0.0, 0.0, 0.0)))
    ref = render(scene, backend=GLImpostorBackend, supersample=8).image   # the exact disc
    err = {}
    for n in (1, 4, 9):
        img = render(scene, backend=backend, coverage="analytic", shade_samples=n,
                     shade_lod_px=0).image
        err[n] = float(np.abs(img - ref).sum())
    assert err[9] < err[1] and err[4] < err[1], err


def test_shade_samples_takes_only_its_rules():
    from scenes import InputError
    for bad in ("2", "16", "0", "4.5"):
        with pytest.raises(InputError, match="shade_samples"):
            GLImpostorBackend().settings({"shade_samples": bad})
    assert GLImpostorBackend().settings({"shade_samples": "9"})["shade_samples"] == 9
