"""gl-impostor: exact silhouettes, agreement with gl-tess as the level of detail refines."""
import numpy as np
import pytest

from backends.gl_impostor import GLImpostorBackend
from harness.metrics import droplet_mask, ssim
from scenes.generators import HARD_CASES, generate
from tests.gl_helpers import CULLING_MODES, render, silhouette_distance_px, single

pytestmark = pytest.mark.gl


@pytest.mark.parametrize("case", ["centre", "close-corner"])
def test_silhouette_within_quarter_pixel(case):
    scene = single((0.1, -0.05, 0), 0.3) if case == "centre" else \
        generate("hard-cases", 1, 0, params={"case": "close-corner"})
    fr = render(scene, backend=GLImpostorBackend)
    dist = silhouette_distance_px(scene)
    cov = fr.coverage > 0.5
    assert dist[cov].max() <= 0.25
    assert dist[~cov].min() >= -0.25
    assert cov.sum() > 100


def test_tess_converges_to_the_impostor_as_lod_refines(record_property):
    scene = generate("hard-cases", 40, 0, params={"case": "ior-high"}, resolution=(320, 180))
    imp = render(scene, backend=GLImpostorBackend, supersample=2)
    mask = droplet_mask(imp.coverage)
    scores = []
    for lod in (0.01, 0.05, 0.25, 1.0, 2.0):
        t = render(scene, lod_px=lod, supersample=2)
        scores.append(ssim(t.image, imp.image, mask)[1])
    record_property("ssim_vs_lod", scores)
    assert scores[0] >= 0.995, scores
    assert all(a > b for a, b in zip(scores, scores[1:])), scores


def test_same_depth_peeling_and_culling():
    scene = generate("tire-spray", 5000, 1, resolution=(320, 180))
    base = render(scene, backend=GLImpostorBackend, composite="transmit", peel_layers=4)
    assert base.counts["layers_used"] >= 2
    for mode in CULLING_MODES:
        fr = render(scene, backend=GLImpostorBackend, composite="transmit", peel_layers=4,
                    culling=mode)
        assert np.abs(fr.image - base.image).max() <= 1e-6, mode


@pytest.mark.parametrize("case", HARD_CASES)
def test_hard_cases_finite(case):
    scene = generate("hard-cases", 40, 0, params={"case": case})
    fr = render(scene, backend=GLImpostorBackend, supersample=2)
    assert np.isfinite(fr.image).all() and fr.image.min() >= 0
