"""gl-tess on the GL device: silhouettes, level of detail, shading against the float64 model,
depth-peeling compositing, compiled-out effects, finite images on the hard cases."""
import numpy as np
import pytest

from scenes import Camera, Droplets, Environment, Material, Scene, Sun
from scenes.generators import HARD_CASES, generate
from backends.gl.lod import levels
from tests.gl_helpers import render, silhouette_distance_px, single
from tests import reference_model as ref

pytestmark = pytest.mark.gl


def silhouette_error(scene, **settings):
    fr = render(scene, supersample=1, **settings)
    dist = silhouette_distance_px(scene)
    cov = fr.coverage > 0.5
    too_far_out = dist[cov].max()                 # covered pixels outside the silhouette
    missed_in = -dist[~cov & (dist < 0)].min() if (~cov & (dist < 0)).any() else 0.0
    return too_far_out, missed_in, fr


@pytest.mark.parametrize("case", ["centre", "close-corner"])
def test_silhouette_within_half_pixel(case):
    if case == "centre":
        scene = single((0.1, -0.05, 0), 0.3)
    else:
        scene = generate("hard-cases", 1, 0, params={"case": "close-corner"})
    out, missed, fr = silhouette_error(scene, lod_px=0.5)
    assert out <= 0.02, f"covered a pixel {out:.3f} px outside the exact silhouette"
    assert missed <= 0.5 + 0.02, f"missed a pixel {missed:.3f} px inside the silhouette"
    assert np.isfinite(fr.image).all()


def test_paper_orientation_error_measured(record_property):
    """The paper's view-z hemisphere is not the visible cap under perspective: off-axis and
    close it misses part of the silhouette. Measured here, against the eye-facing cap."""
    scene = generate("hard-cases", 1, 0, params={"case": "close-corner"})
    eye_out, eye_miss, _ = silhouette_error(scene, lod_px=0.5, orientation="eye")
    pap_out, pap_miss, _ = silhouette_error(scene, lod_px=0.5, orientation="paper")
    record_property("silhouette_px_eye", float(max(eye_out, eye_miss)))
    record_property("silhouette_px_paper", float(max(pap_out, pap_miss)))
    assert max(pap_out, pap_miss) > max(eye_out, eye_miss) + 1.0


def test_primitive_count_matches_lod_formula():
    scene = generate("cloud", 3000, seed=4, resolution=(320, 180))
    for lod_px in (0.25, 0.5, 2.0):
        L, ambiguous = levels(scene, lod_px)
        fr = render(scene, lod_px=lod_px, peel_layers=1)
        lo = int((2 * L ** 2).sum() - (2 * L[ambiguous] ** 2).sum()
                 + (2 * np.maximum(L[ambiguous] - 1, 0) ** 2).sum())
        hi = int((2 * L ** 2).sum() - (2 * L[ambiguous] ** 2).sum()
                 + (2 * (L[ambiguous] + 1) ** 2).sum())
        got = fr.counts["primitives_layer0"]
        assert lo <= got <= hi, (lod_px, got, lo, hi)
        assert ambiguous.mean() < 0.01


def test_detail_monotone_in_distance():
    counts = []
    for z in (0.5, 1.0, 2.0, 4.0, 8.0, 16.0, 32.0):
        cam = Camera(position=(0, 0, z), target=(0, 0, 0), resolution=(320, 180), far=100)
        scene = Scene("d", cam, Droplets([[0, 0, 0]], [0.1]))
        L, _ = levels(scene)
        fr = render(scene, peel_layers=1)
        assert fr.counts["primitives_layer0"] == 2 * int(L[0]) ** 2
        counts.append(fr.counts["primitives_layer0"])
    assert all(a >= b for a, b in zip(counts, counts[1:])) and counts[0] > counts[-1]
    assert counts[-1] == 2                        # the minimum detail: one quad


def test_fixed_level_and_behind_camera():
    scene = Scene("b", Camera(position=(0, 0, 3), target=(0, 0, 0), resolution=(160, 120)),
                  Droplets([[0, 0, 0], [0, 0, 5], [0, 0, 3.2]], [0.1, 0.1, 0.1]))
    fr = render(scene, fixed_level=10, peel_layers=1)
    # only the droplet in front is drawn; the one behind and the one beside the eye are culled
    assert fr.counts["primitives_layer0"] == 2 * 10 ** 2


# the float64 model (tests/reference_model.py) is the paper's shading
PAPER = {"sun_model": "paper"}


def _shading_scene(**mat):
    cam = Camera(position=(0, 0, 2.2), target=(0, 0, 0), resolution=(160, 120), fov_y_deg=30)
    return Scene("shade", cam, Droplets([[0, 0, 0]], [0.25]), material=Material(**mat),
                 environment=Environment(), sun=Sun(direction=(0.3, -0.4, -0.87),
                                                    irradiance=(2.0, 1.8, 1.5)))


def _against_float64(scene, composite, env_orders=1):
    """GL's and the float64 model's colours at the pixels well inside the droplet (away from
    the rim, where facets and coverage differ), and the relative error between them."""
    fr = render(scene, fixed_level=64, composite=composite, peel_layers=2,
                env_orders=env_orders, **PAPER)
    py, px = np.nonzero(silhouette_distance_px(scene) < -3)
    want = ref.render_pixels(scene, px + 0.5, py + 0.5, composite=composite,
                             env_orders=env_orders)
    got = fr.image[py, px].astype(np.float64)
    return got, want, np.abs(got - want) / (np.abs(want) + 0.02), (px + 0.5, py + 0.5)


@pytest.mark.parametrize("mat", [
    dict(ior=1.333, roughness=0.3, absorption=(0, 0, 0)),
    dict(ior=1.333, roughness=0.2, absorption=(3, 1, 0.5), diffuse_weight=0.4),
    dict(ior=1.8, roughness=0.25, absorption=(1, 1, 1)),
    dict(ior=2.5, roughness=0.3, absorption=(0, 0, 0)),
], ids=["water", "water-diffuse-absorb", "n1.8", "n2.5"])
@pytest.mark.parametrize("composite", ["transmit", "opaque"])
def test_shading_matches_float64_model(mat, composite):
    _, _, err, _ = _against_float64(_shading_scene(**mat), composite)
    # float32 on the device vs float64; the 1 % tail is the terminator, where a facet normal
    # and the exact one can fall on different sides of dot(L, n) = 0
    assert np.percentile(err, 99) < 2e-3, np.percentile(err, [50, 99, 100])
    assert np.median(err) < 2e-4


@pytest.mark.parametrize("mat", [dict(ior=1.333, roughness=0.3, absorption=(3, 1, 0.5)),
                                 dict(ior=1.8, roughness=0.25, absorption=(0, 0, 0))],
                         ids=["water-absorb", "n1.8"])
@pytest.mark.parametrize("composite", ["transmit", "opaque"])
def test_internal_orders_of_the_environment_match_float64(mat, composite):
    """env_orders = 3: the light reflected once and twice inside before it leaves (4.4 %
    and 0.6 % of a water droplet's light), against the float64 model, which finds each next
    point by intersecting the sphere again; leaving them out is seen."""
    scene = _shading_scene(**mat)
    got, want, err, (px, py) = _against_float64(scene, composite, env_orders=3)
    assert np.percentile(err, 99) < 2e-3, np.percentile(err, [50, 99, 100])
    paper = ref.render_pixels(scene, px, py, composite=composite)
    miss = np.abs(got - paper) / (np.abs(want) + 0.02)
    assert np.percentile(miss, 90) > 1e-2, np.percentile(miss, [50, 90])


def test_depth_peeling_matches_cpu_compositing():
    rng = np.random.default_rng(3)
    c = np.stack([rng.uniform(-0.25, 0.25, 12), rng.uniform(-0.2, 0.2, 12),
                  rng.uniform(-0.6, 0.6, 12)], 1)
    r = rng.uniform(0.08, 0.16, 12)
    cam = Camera(position=(0, 0, 2.5), target=(0, 0, 0), resolution=(160, 120), fov_y_deg=35)
    scene = Scene("peel", cam, Droplets(c, r), material=Material(roughness=0.3),
                  environment=Environment(), sun=Sun(irradiance=(1, 1, 1)))
    fr = render(scene, fixed_level=48, peel_layers=8, composite="transmit", **PAPER)
    assert 3 <= fr.counts["layers_used"] < 8      # stopped early at an empty layer
    # away from any rim, in the image interior
    dists = np.stack([silhouette_distance_px(scene, k) for k in range(12)])
    near_rim = (np.abs(dists) < 2.5).any(axis=0)
    py, px = np.nonzero(~near_rim)
    want = ref.render_pixels(scene, px + 0.5, py + 0.5, layers=8, composite="transmit")
    got = fr.image[py, px].astype(np.float64)
    err = np.abs(got - want) / (np.abs(want) + 0.02)
    assert np.percentile(err, 99) < 2e-3, np.percentile(err, [50, 99, 100])
    # with one layer only the nearest droplets show: the result must differ where they overlap
    one = render(scene, fixed_level=48, peel_layers=1, composite="transmit", **PAPER)
    assert np.abs(one.image - fr.image).max() > 0.01


def test_switched_off_effects_change_nothing_else():
    base = dict(ior=1.333, roughness=0.2, absorption=(2.0, 1.0, 0.5))
    f0 = render(_shading_scene(**base, diffuse_weight=0.0), fixed_level=32, **PAPER)
    f1 = render(_shading_scene(**base, diffuse_weight=1.0), fixed_level=32, **PAPER)
    fh = render(_shading_scene(**base, diffuse_weight=0.5), fixed_level=32, **PAPER)
    assert "HAS_DIFFUSE" not in f0.extra["defines"] and "HAS_DIFFUSE" in f1.extra["defines"]
    # the diffuse term adds linearly; everything else is the same with it compiled out
    np.testing.assert_allclose(fh.image - f0.image, 0.5 * (f1.image - f0.image), atol=2e-6)
    g0 = render(_shading_scene(ior=1.333, roughness=0.2, absorption=(0, 0, 0)), fixed_level=32,
                **PAPER)
    g1 = render(_shading_scene(ior=1.333, roughness=0.2, absorption=(1e-9, 1e-9, 1e-9)),
                fixed_level=32, **PAPER)
    assert "HAS_ABSORPTION" not in g0.extra["defines"] and "HAS_ABSORPTION" in g1.extra["defines"]
    np.testing.assert_allclose(g0.image, g1.image, atol=2e-6)


@pytest.mark.parametrize("case", HARD_CASES)
@pytest.mark.parametrize("orientation", ["eye", "paper"])
def test_hard_case_images_finite(case, orientation):
    scene = generate("hard-cases", 40, 0, params={"case": case})
    fr = render(scene, orientation=orientation, supersample=2)
    assert np.isfinite(fr.image).all()
    assert fr.image.min() >= 0
    assert fr.counts["layers_used"] >= 1


def test_large_draws_match_the_exact_coverage():
    """Mesa llvmpipe 22.3 corrupts a tessellated draw of more than 65535 vertices (seen here:
    sliver triangles joining droplets); draws are split below that, on every driver."""
    from backends.gl_impostor import GLImpostorBackend
    scene = generate("tire-spray", 10000, 0, resolution=(320, 180))
    exact = render(scene, backend=GLImpostorBackend).coverage.sum()
    for mode in ("none", "cascade"):
        fr = render(scene, fixed_level=8, culling=mode, composite="transmit")
        assert abs(fr.coverage.sum() - exact) / exact < 0.05, (mode, fr.coverage.sum(), exact)
