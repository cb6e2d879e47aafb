"""Metrics: identical -> 1, perturbations ordered, fixed data range, droplet region."""
import numpy as np
import pytest
from skimage.metrics import structural_similarity

from harness.score import metrics


@pytest.fixture
def img():
    rng = np.random.default_rng(0)
    y, x = np.mgrid[0:90, 0:160] / 90.0
    base = np.stack([0.3 + 0.2 * np.sin(6 * x), 0.4 + 0.2 * np.cos(5 * y), 0.5 * x * y], -1)
    return base + 0.02 * rng.random(base.shape)


def test_identical_images(img):
    full, region, smap = metrics.ssim(img, img, np.ones(img.shape[:2], bool))
    assert full == pytest.approx(1.0) and region == pytest.approx(1.0)
    assert np.allclose(smap, 1.0)
    assert metrics.psnr(img, img) == float("inf")


def test_known_perturbations_are_ordered(img):
    rng = np.random.default_rng(1)
    noise = rng.standard_normal(img.shape)
    scores = [metrics.ssim(img + s * noise, img)[0] for s in (0.005, 0.02, 0.05, 0.1)]
    assert all(a > b for a, b in zip(scores, scores[1:]))
    psnrs = [metrics.psnr(img + s * noise, img) for s in (0.005, 0.02, 0.05, 0.1)]
    assert all(a > b for a, b in zip(psnrs, psnrs[1:]))


def test_data_range_is_fixed(img):
    """A dark pair is not rescaled to its own range: data_range stays 1 on the tone map."""
    dark, darker = img * 0.02, img * 0.02 * 1.1
    got = metrics.ssim(darker, dark)[0]
    a, b = metrics.tonemap(darker), metrics.tonemap(dark)
    want = structural_similarity(a, b, **metrics.SSIM_ARGS)
    assert got == pytest.approx(want)
    auto = structural_similarity(a, b, **{**metrics.SSIM_ARGS,
                                          "data_range": float(b.max() - b.min())})
    assert got != pytest.approx(auto)


def test_tonemap_is_srgb_and_clamped():
    x = np.array([0.0, 0.0031308, 0.5, 1.0, 7.0, -1.0, np.nan])
    t = metrics.tonemap(x)
    assert t[0] == 0 and t[3] == pytest.approx(1.0) and t[4] == pytest.approx(1.0)
    assert t[5] == 0 and t[6] == 0
    assert t[2] == pytest.approx(1.055 * 0.5 ** (1 / 2.4) - 0.055)


def test_droplet_region_isolates_the_error(img):
    cov = np.zeros(img.shape[:2])
    cov[30:50, 60:90] = 0.3
    mask = metrics.droplet_mask(cov, 2)
    assert mask.sum() == (20 + 4) * (30 + 4) - 4 * 3   # dilated by a disk of radius 2
    bad = img.copy()
    bad[30:50, 60:90] += 0.2
    full, region, _ = metrics.ssim(bad, img, mask)
    assert region < full < 1.0
