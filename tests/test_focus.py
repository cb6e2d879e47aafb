"""The reference's samples where the droplet scores read it (backends/mitsuba/focus.py): the
region holds every pixel the scores read, and there the focused render is mi.render's estimate
(same mean) with less noise (stratified pixel positions), with fewer samples elsewhere."""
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


def test_the_disc_dilation_is_the_distance_transforms():
    """focus.dilate (numpy only) against scipy's Euclidean distance transform, on random
    masks and radii, whole and fractional, up to wider than the mask."""
    from scipy.ndimage import distance_transform_edt
    rng = np.random.default_rng(0)
    for _ in range(300):
        h, w = rng.integers(1, 50, 2)
        mask = rng.random((h, w)) < rng.choice([0.002, 0.02, 0.2])
        mask[rng.integers(h), rng.integers(w)] = True
        radius = float(rng.choice([0, 0.5, 1, 1.5, 2.9, 7.07, 12, 12.5, 60]))
        want = distance_transform_edt(~mask) <= radius
        assert np.array_equal(focus.dilate(mask, radius), want), (h, w, radius)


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


def test_a_pixels_samples_are_stratified_and_each_is_uniform():
    """pixel_offsets: the first 2^m samples of a pixel hold one point in every elementary
    interval of area 2^-m (all seven shapes at m = 6), and over many pixels and seeds each
    sample's position is uniform and the two coordinates are uncorrelated."""
    import drjit as dr
    from tests.conftest import mitsuba
    mi = mitsuba()
    n, pixels = 64, 512
    pix = np.repeat(np.arange(pixels, dtype=np.uint32), n)
    rank = np.tile(np.arange(n, dtype=np.uint32), pixels)
    for seed in (0, 7):
        o = focus.pixel_offsets(mi, dr, mi.UInt32(pix), mi.UInt32(rank), seed)
        x = np.array(o.x, np.float64).reshape(pixels, n)
        y = np.array(o.y, np.float64).reshape(pixels, n)
        assert ((0 <= x) & (x < 1) & (0 <= y) & (y < 1)).all()
        for a in range(7):                                 # 2^a x 2^(6-a) cells
            cell = (x * 2 ** a).astype(int) * 2 ** (6 - a) + (y * 2 ** (6 - a)).astype(int)
            assert all(len(np.unique(c)) == n for c in cell), a
        for v in (x[:, 5], y[:, 5]):                       # one rank across pixels: uniform
            counts = np.histogram(v, 8, (0, 1))[0]
            assert abs(counts - pixels / 8).max() < 5 * np.sqrt(pixels / 8), counts
        assert abs(np.corrcoef(x[:, 5], y[:, 5])[0, 1]) < 0.15
        assert abs(np.corrcoef(x[:-1, 5], x[1:, 5])[0, 1]) < 0.15      # neighbouring pixels
    assert not np.allclose(x, np.array(focus.pixel_offsets(
        mi, dr, mi.UInt32(pix), mi.UInt32(rank), 1).x).reshape(pixels, n))   # seed reaches it


def test_a_focused_render_is_mitsubas_estimate_with_less_noise_where_the_scores_read():
    """Against mi.render (outside_share 1, independent pixel positions) at the same spp: near
    the droplets the difference has no mean, and the focused render is less noisy (stratified
    pixels): two focused seeds differ less than two mi.render seeds. Elsewhere it is noisier
    (fewer samples). A shifted or transposed pixel, a lost sample or a shared seed would fail it
    (measured before stratification: a pixel's shift read 2.9 and 3 % less light 2.0 on the
    first ratio, which now reads 0.75; the mean's test catches a bias on its own)."""
    scene = generate("tire-spray", 200, 0, resolution=(128, 72))
    near = focus.region(scene)
    assert 0.05 < near.mean() < 0.9
    f0, f1 = (_render(scene, spp=32, seed=s) for s in (0, 3))
    a, b = (_render(scene, spp=32, seed=s, outside_share=1.0) for s in (1, 2))
    y = lambda im: im.mean(axis=-1)                       # noqa: E731
    d_fa, d_ab, d_ff = y(f0) - y(a), y(a) - y(b), y(f0) - y(f1)
    mad = lambda d, m: float(np.mean(np.abs(d[m])))        # noqa: E731 (robust to fireflies)
    # independent noise: |f - a| / |a - b| = sqrt((v_f + v_a) / 2 v_a), in (0.71, 1] for v_f <= v_a
    ratio = mad(d_fa, near) / mad(d_ab, near)
    assert 0.72 < ratio < 1.05, ratio
    strat = mad(d_ff, near) / mad(d_ab, near)      # measured 0.30; unstratified reads ~1
    assert strat < 0.6, strat
    assert abs(d_fa[near].mean()) < 4 * d_ab[near].std() / np.sqrt(near.sum()) + 1e-9
    # elsewhere 4 samples against 32 (stratified both, outside_share 0.999 is 32 everywhere):
    # the spread grows by sqrt(8) where the pixel's noise is 1/N, more where it is edges'
    g0, g1 = (_render(scene, spp=32, seed=s, outside_share=0.999) for s in (4, 5))
    far = mad(d_ff, ~near) / mad(y(g0) - y(g1), ~near)
    assert 2.4 < far < 6, far
    assert not np.array_equal(f0, f1)                     # the seed reaches the sampler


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
