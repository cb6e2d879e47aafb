"""Refactors change no pixel: each golden case renders bit-identically to the frame stored
in tests/data/golden on the device that stored it (other devices are told apart by the
device string and skip: their floats differ legitimately)."""
import numpy as np
import pytest

from tests import golden

GL_CASES = [n for n, c in golden.CASES.items() if c[0] != "mitsuba"]


def _check(name):
    ref = np.load(golden.DIR / f"{name}.npz")
    img, cov, dev = golden.render(name)
    if dev != str(ref["device"]):
        pytest.skip(f"golden frames are from {ref['device']}, this is {dev}")
    assert img.dtype == np.float32 and img.shape == ref["image"].shape
    assert np.array_equal(img, ref["image"]), \
        f"{name}: {np.count_nonzero(img != ref['image'])} values differ"
    if ref["coverage"].size:
        assert np.array_equal(cov, ref["coverage"])


@pytest.mark.gl
@pytest.mark.parametrize("name", GL_CASES)
def test_gl_frames_are_unchanged(name):
    _check(name)


@pytest.mark.mitsuba
def test_ground_truth_frame_is_unchanged():
    _check("mitsuba-tire")


def test_golden_cases_are_not_trivial():
    """A golden frame that shows no droplet would pass any refactor."""
    for name in golden.CASES:
        ref = np.load(golden.DIR / f"{name}.npz")
        assert ref["coverage"].sum() >= 10, name     # pixels covered
        assert np.ptp(ref["image"]) > 0, name
