"""depth_order = abuffer on the GL device: one droplet pass into per-pixel lists, composed in
the resolve. Where coverage composes as independent (transmit, raster) it is the depth
peeling of every layer; with analytic coverage its 8 x 8 masks make droplets that cover the
same part of a pixel hide each other there (float64 references: the exact disc areas)."""
import csv
import dataclasses as dc
import json
import math

import numpy as np
import pytest

import backends.gl.abuffer as abuffer
from backends.gl_impostor import GLImpostorBackend
from backends.gl_tess import GLTessBackend
from scenes import Camera, Droplets
from scenes.generators import generate
from tests.conftest import run_cli
from tests.gl_helpers import CULLING_MODES, render, single

pytestmark = pytest.mark.gl
BACKENDS = [GLTessBackend, GLImpostorBackend]
CAM = dict(position=(0, 0, 3), target=(0, 0, 0), resolution=(160, 120))


@pytest.fixture(scope="module")
def spray():
    return generate("tire-spray", 3000, 0, resolution=(160, 90))


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("coverage,composite", [("analytic", "transmit"),
                                                ("raster", "transmit"), ("raster", "opaque")])
def test_it_is_every_peel_layer_where_coverage_composes_independently(backend, spray,
                                                                      coverage, composite):
    s = dict(coverage=coverage, composite=composite)
    peel = render(spray, backend=backend, peel_layers=64, **s)
    ab = render(spray, backend=backend, depth_order="abuffer", **s)
    assert ab.counts["abuffer_dropped"] == 0 and ab.counts["layers_used"] == 1
    assert peel.counts["layers_used"] < abuffer.DEPTH and ab.counts["abuffer_beyond_depth"] == 0
    if composite == "transmit":
        assert peel.counts["layers_used"] >= 2          # the lists do hold several layers
    # float32 rounding of another order of operations
    np.testing.assert_allclose(ab.image, peel.image, rtol=1e-4, atol=1e-6)
    np.testing.assert_allclose(ab.coverage, peel.coverage, rtol=1e-4, atol=1e-6)


def _row(r_px, offsets_px, depth_scale=None):
    """Droplets of projected radius r_px whose centres are offsets_px (pixels: x, or (x, y))
    from the centre of the pixel just right of and below the image centre; depth_scale[k]:
    droplet k moved along its line of sight by that factor (its radius too, so its
    silhouette stays)."""
    cam = Camera(**CAM)
    D = 3.0
    t = r_px / cam.px_scale
    R = D * t / math.sqrt(1 + t * t)
    px = D / cam.px_scale                               # a pixel at the droplets' distance
    centres, radii = [], []
    for k, off in enumerate(offsets_px):
        dx, dy = (off, 0.0) if np.isscalar(off) else off
        c = np.array([(0.5 + dx) * px, (-0.5 + dy) * px, 0.0])
        f = 1.0 if depth_scale is None else depth_scale[k]
        eye = np.asarray(CAM["position"], float)
        centres.append(eye + f * (c - eye))
        radii.append(f * R)
    return dc.replace(single((0, 0, 0), R, cam=cam), droplets=Droplets(centres, radii))


@pytest.mark.parametrize("backend", BACKENDS)
def test_a_shallow_resolve_is_the_peel_layers_as_deep_and_counts_the_rest(backend, spray,
                                                                          monkeypatch):
    """The resolve composes a pixel's nearest DEPTH nodes, as DEPTH peel layers show its
    nearest DEPTH fragments; the nodes it left out are counted."""
    monkeypatch.setattr(abuffer, "DEPTH", 3)
    s = dict(coverage="analytic", composite="transmit")
    peel = render(spray, backend=backend, peel_layers=3, **s)
    ab = render(spray, backend=backend, depth_order="abuffer", **s)
    np.testing.assert_allclose(ab.image, peel.image, rtol=1e-4, atol=1e-6)
    assert ab.counts["abuffer_beyond_depth"] > 0


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("r_px", [0.3, 1.5])
def test_a_droplet_hidden_behind_one_of_the_same_silhouette_adds_nothing(backend, r_px):
    """Independent coverage (the peel layers) would add (1 - a) a of the one behind."""
    front = _row(r_px, [0.0])
    both = _row(r_px, [0.0, 0.0], depth_scale=[1.0, 2.0])
    want = math.pi * r_px ** 2
    got = render(both, backend=backend, coverage="analytic", depth_order="abuffer")
    alone = render(front, backend=backend, coverage="analytic", depth_order="abuffer")
    peel = render(both, backend=backend, coverage="analytic", peel_layers=4)
    assert got.coverage.sum() == pytest.approx(want, rel=0.02)
    assert np.abs(got.image - alone.image).max() < 0.02 * alone.image.max()
    assert peel.coverage.sum() > 1.05 * want           # what the masks take out


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("apart", [[-0.33, 0.33], [(0, -0.33), (0, 0.33)],
                                   [(-0.24, -0.24), (0.24, 0.24)]], ids=["x", "y", "diagonal"])
def test_two_droplets_side_by_side_in_a_pixel_add_both_areas(backend, apart):
    """Disjoint discs of 0.3 px in one pixel: their areas add (the peel layers take out
    a1 a2 where they share a pixel)."""
    both = _row(0.3, apart)
    want = 2 * math.pi * 0.3 ** 2
    got = render(both, backend=backend, coverage="analytic", depth_order="abuffer")
    peel = render(both, backend=backend, coverage="analytic", peel_layers=4)
    assert got.coverage.sum() == pytest.approx(want, rel=0.02)
    assert peel.coverage.sum() < 0.96 * want


@pytest.mark.parametrize("backend", BACKENDS)
def test_an_overflowing_abuffer_grows_and_draws_the_frame_again(backend, spray, monkeypatch):
    want = render(spray, backend=backend, coverage="analytic", depth_order="abuffer")
    monkeypatch.setattr(abuffer, "NODES_PER_PIXEL", 0.01)
    got = render(spray, backend=backend, coverage="analytic", depth_order="abuffer")
    assert got.counts["abuffer_fragments"] > 0.01 * 160 * 90
    assert got.counts["abuffer_dropped"] == 0
    assert np.array_equal(got.image, want.image)


def test_a_full_abuffer_counts_what_it_dropped(spray, monkeypatch):
    monkeypatch.setattr(abuffer, "MAX_NODES", 100)
    fr = render(spray, backend=GLImpostorBackend, coverage="analytic", depth_order="abuffer")
    n = fr.counts["abuffer_fragments"]
    assert n > 100 and fr.counts["abuffer_dropped"] == n - 100
    assert np.isfinite(fr.image).all()
    assert 0 < fr.coverage.sum() < render(spray, backend=GLImpostorBackend,
                                          coverage="analytic").coverage.sum()


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("culling", CULLING_MODES)
@pytest.mark.parametrize("stage", ["feedback", "compute"])
def test_culling_leaves_the_abuffer_image_as_it_was(backend, spray, culling, stage):
    """Culling keeps every droplet a pixel shows (the compute stage in another order: the
    resolve's order is by depth, ties by node, so the image is the same)."""
    s = dict(coverage="analytic", depth_order="abuffer")
    want = render(spray, backend=backend, **s)
    got = render(spray, backend=backend, culling=culling, cull_stage=stage, **s)
    assert got.counts["culling_passes"][0]["culled"] > 0
    np.testing.assert_allclose(got.image, want.image, rtol=1e-5, atol=1e-7)


def test_the_abuffer_through_the_cli(tmp_path):
    """What a user types: the run's record names the A-buffer's define and counts, and
    results.csv says nothing was dropped."""
    p = run_cli("run", "tire-spray", "--particles", 300, "--resolution", "160x90",
                "--backend", "gl-impostor", "--set", "depth_order=abuffer",
                "--set", "coverage=analytic", "--no-gt", "--results", tmp_path, "--quiet")
    assert p.returncode == 0, p.stderr
    run = json.loads(next(tmp_path.glob("*/gl-impostor/run.json")).read_text())
    assert "ABUFFER" in run["frame_extra"]["defines"]
    assert run["counts"]["abuffer_fragments"] > 0 and run["counts"]["abuffer_dropped"] == 0
    row = next(csv.DictReader(next(tmp_path.glob("*/results.csv")).open()))
    assert row["count.abuffer_dropped"] == "0"
