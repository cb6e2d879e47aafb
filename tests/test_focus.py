"""The reference's samples where the droplet scores read it (backends/mitsuba/focus.py): the
region holds every pixel the scores read, and there the focused render is the same estimate
as mi.render's (same mean, same noise), with fewer samples elsewhere."""
import dataclasses as dc

import numpy as np
import pytest
from scipy.ndimage import binary_dilation
from skimage.morphology import disk

from backends.mitsuba import focus
from backends.mitsuba.backend import MitsubaBackend
from harness.score.droplet_metrics import footprints
from scenes import Droplets
from scenes.generators import generate

pytestmark = pytest.mark.mitsuba


@pytest.mark.parametrize("arg", ["tire-spray", "hard-cases"])
def test_the_region_holds_every_pixel_a_droplet_score_reads(arg):
    scene = generate(arg, 1000, 0)
    ids, _ = footprints(scene)
    reads = binary_dilation(ids >= 0, disk(focus.MARGIN_PX).astype(bool))
    near = focus.region(scene)
    assert not (reads & ~near).any(), int((reads & ~near).sum())
    if arg == "tire-spray":                              # the point of it: most is left out
        assert near.mean() < 0.3, near.mean()
    spp = focus.sample_counts(near, 64, 0.125)
    assert set(np.unique(spp)) == {8, 64} and (spp[near] == 64).all()


def test_no_droplet_in_view_or_one_at_the_eye_gets_spp_everywhere():
    scene = generate("tire-spray", 100, 0, resolution=(64, 36))
    empty = dc.replace(scene, droplets=Droplets(np.zeros((0, 3)), np.zeros(0)))
    assert (focus.sample_counts(focus.region(empty), 16, 0.125) == 16).all()
    eye = np.asarray(scene.camera.position, np.float64)
    look = np.asarray(scene.camera.target, np.float64) - eye
    at_eye = Droplets((eye + 1.01 * scene.camera.near * look / np.linalg.norm(look))[None],
                      np.array([0.5 * scene.camera.near]))
    assert focus.region(dc.replace(scene, droplets=at_eye)).all()


def _render(scene, **s):
    b = MitsubaBackend()
    b.prepare(scene, b.settings({"coverage_spp": 0, **s}))
    try:
        return b.render().image.astype(np.float64)
    finally:
        b.close()


def test_a_focused_render_is_mitsubas_estimate_where_the_scores_read():
    """Against mi.render (outside_share 1) at the same spp: near the droplets the difference
    has no mean and the spread two mi.render seeds have; elsewhere it is noisier (fewer
    samples). A shifted or transposed pixel, a lost sample or a shared seed would fail it
    (measured: a pixel's shift reads 2.9 and 3 % less light 2.0, against 0.97)."""
    scene = generate("tire-spray", 200, 0, resolution=(128, 72))
    near = focus.region(scene)
    assert 0.05 < near.mean() < 0.9
    focused = _render(scene, spp=32, seed=0)
    a, b = (_render(scene, spp=32, seed=s, outside_share=1.0) for s in (1, 2))
    y = lambda im: im.mean(axis=-1)                       # noqa: E731
    d_fa, d_ab = y(focused) - y(a), y(a) - y(b)
    mad = lambda d, m: float(np.mean(np.abs(d[m])))        # noqa: E731 (robust to fireflies)
    ratio = mad(d_fa, near) / mad(d_ab, near)
    assert 0.9 < ratio < 1.1, ratio                        # 3 % darker reads 2.0, a pixel's shift 2.9
    assert abs(d_fa[near].mean()) < 4 * d_ab[near].std() / np.sqrt(near.sum()) + 1e-9
    # 4 samples against 32: the spread of the difference grows by sqrt((1/4 + 1/32) / (2/32))
    far = mad(d_fa, ~near) / mad(d_ab, ~near)
    assert 1.7 < far < 2.6, far
    seed1 = _render(scene, spp=32, seed=1)
    assert not np.array_equal(seed1, focused)             # the seed reaches the sampler


def test_the_null_image_is_sampled_where_the_droplets_it_lacks_are(tmp_path):
    """The null job renders the scene without droplets, and the scores read it where the
    droplets are: it gets the scene's region (not spp everywhere), and its cache key follows
    the droplets it was focused on."""
    from harness.jobs import render
    from scenes import io as scene_io
    scene = generate("tire-spray", 200, 0, resolution=(128, 72))
    other = generate("tire-spray", 200, 1, resolution=(128, 72))
    want = int(focus.sample_counts(focus.region(scene), 8, 0.125).sum())
    assert want < 8 * 128 * 72
    records, keys = [], []
    for i, sc in enumerate((scene, other)):
        scene_io.freeze(sc, tmp_path / f"s{i}")
        job = {"scene": str(tmp_path / f"s{i}" / scene_io.FROZEN), "scene_id": sc.id,
               "backend": "mitsuba", "settings": {"spp": 8, "coverage_spp": 0},
               "out": str(tmp_path / f"null{i}"), "droplets": "none", "use_cache": False}
        records.append(render.run(job))
        null, read = render._scene(job)
        b = MitsubaBackend()
        keys.append(render._cache_key({**job, "use_cache": True}, null, read, b,
                                      b.settings(job["settings"])))
    assert records[0]["scene"]["droplets"] == 0
    assert records[0]["counts"]["samples"] == want
    assert records[1]["counts"]["samples"] != want        # the other scene's region
    assert keys[0] != keys[1]
