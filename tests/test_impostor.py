"""gl-impostor: exact silhouettes, agreement with gl-tess as the level of detail refines."""
import numpy as np
import pytest

from backends.gl_impostor import GLImpostorBackend
from harness.score.metrics import droplet_mask, ssim
from scenes.generators import HARD_CASES, generate
from scenes import Droplets, Scene
from scenes.model import Camera
from tests.gl_helpers import CULLING_MODES, render, silhouette_distance_px, single

pytestmark = pytest.mark.gl


@pytest.mark.parametrize("impostor", ["sprite", "quad"])
@pytest.mark.parametrize("case", ["centre", "close-corner", "sub-pixel"])
def test_silhouette_within_quarter_pixel(case, impostor):
    scene = {"centre": lambda: single((0.1, -0.05, 0), 0.3),
             "sub-pixel": lambda: single((0.1, -0.05, 0), 0.3,
                                         cam=Camera(position=(0, 0, 3), target=(0, 0, 0),
                                                    resolution=(40, 30))),
             "close-corner": lambda: generate("hard-cases", 1, 0,
                                              params={"case": "close-corner"})}[case]()
    fr = render(scene, backend=GLImpostorBackend, impostor=impostor)
    dist = silhouette_distance_px(scene)
    cov = fr.coverage > 0.5
    assert dist[cov].max() <= 0.25
    assert dist[~cov].min() >= -0.25
    assert cov.sum() > (100 if case != "sub-pixel" else 8)


def test_sprites_draw_what_quads_draw_and_large_droplets_fall_back_to_quads():
    """The point-sprite impostor (no geometry shader) against the geometry-shader quads: the
    same pixels, the same peeling, the same light (the sprite's vertex stage sets up each
    droplet's sun splats, the quad's fragments each their own); a droplet larger than the
    driver's largest point is drawn as a quad in the same frame (counts['groups'])."""
    spray = generate("tire-spray", 3000, 2, resolution=(320, 180), params={"radius_mm": 6})
    big = generate("hard-cases", 1, 0, params={"case": "close-corner"}, resolution=(1280, 720))
    cam = spray.camera
    eye = np.asarray(cam.position, float)
    ahead = np.asarray(cam.target, float) - eye
    near = eye + 0.3 * ahead / np.linalg.norm(ahead)     # ~300 px across at 320 x 180
    mixed = Scene("mixed", cam, Droplets(np.vstack([spray.droplets.centers, near]),
                                         np.append(spray.droplets.radii, 0.1)),
                  occluders=spray.occluders, environment=spray.environment, sun=spray.sun,
                  material=spray.material)
    for scene, groups in ((spray, {"sprites": 3000}), (big, {"quads": 1}),
                          (mixed, {"sprites": 3000, "quads": 1})):
        kw = dict(composite="transmit", peel_layers=3, shade_lod_px=0)   # one program a kind
        sprite = render(scene, backend=GLImpostorBackend, impostor="sprite", **kw)
        quad = render(scene, backend=GLImpostorBackend, impostor="quad", **kw)
        assert sprite.counts["groups"] == groups
        assert quad.counts["groups"] == {"quads": scene.count}
        differ = np.abs(sprite.image - quad.image).max(-1) > 1e-5
        assert differ.mean() <= 1e-3, (scene.name, differ.sum())    # float ties at silhouettes
        assert sprite.coverage.sum() > 0
        assert sprite.counts["samples_per_layer"][0] == \
            pytest.approx(quad.counts["samples_per_layer"][0], rel=1e-3)


def test_tess_converges_to_the_impostor_as_lod_refines(record_property):
    scene = generate("hard-cases", 40, 0, params={"case": "ior-high"}, resolution=(320, 180))
    imp = render(scene, backend=GLImpostorBackend, supersample=2)
    mask = droplet_mask(imp.coverage)
    scores = []
    for lod in (0.01, 0.05, 0.25, 1.0, 2.0):
        t = render(scene, lod_px=lod, supersample=2)
        scores.append(ssim(t.image, imp.image, mask)[1])
    record_property("ssim_vs_lod", [float(s) for s in scores])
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
