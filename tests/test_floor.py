"""The floor says when its reference does not converge: shards with plain noise agree more as
groups of them hold more samples, shards whose droplets catch rare glints that saturate the tone
map agree less (tire spray with the sun: docs/measurements/gt-convergence-tire-spray-1e4-
640x360.md), and two shards cannot tell."""
import numpy as np
import pytest

from harness.gt import floor as floormod

H = W = 48


def _scene():
    yy, xx = np.mgrid[:H, :W]
    cov = np.zeros((H, W))
    for cy, cx in [(12, 12), (12, 36), (36, 12), (36, 36), (24, 24)]:
        cov[(yy - cy) ** 2 + (xx - cx) ** 2 < 30] = 1.0
    base = np.repeat((0.2 + 0.3 * cov)[..., None], 3, axis=2)
    return base, cov


def _shards(kind, n=16, seed=0):
    base, cov = _scene()
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        if kind == "noise":
            img = base * (1 + 0.3 * rng.standard_normal(base.shape))
        else:   # a pixel of a droplet catches a glint with probability 1 % a shard
            hit = (rng.random((H, W)) < 0.01) & (cov > 0)
            img = base + 50.0 * hit[..., None]
        out.append(img)
    return np.stack(out), cov


@pytest.mark.parametrize("kind, converges", [("noise", True), ("glints", False)])
def test_converges_says_whether_more_samples_agree_more(kind, converges):
    shards, cov = _shards(kind)
    got = floormod.predicted_floor(shards, cov, with_flip=False)
    assert got["converges"] is converges
    # the trend itself, not only the fit's slope: one shard against one, and the largest groups
    d = {(p, q): x["ssim_cov"] for p, q, x in floormod.split_defects(shards, cov,
                                                                     with_flip=False)}
    largest = min(d, key=lambda pq: 1 / pq[0] + 1 / pq[1])
    assert bool(d[largest] < d[(1, 1)]) is converges


def test_noiseless_shards_converge():
    base, cov = _scene()
    shards = np.stack([base] * 6)
    assert floormod.predicted_floor(shards, cov, with_flip=False)["converges"] is True


def test_two_shards_cannot_tell():
    shards, cov = _shards("noise", n=2)
    assert floormod.predicted_floor(shards, cov, with_flip=False)["converges"] is None


def test_cli_line_and_report_say_so():
    from harness import cli
    from harness.report import page as report
    point = {"entries": {"gl": {"status": "ok", "frame_ms": 1.0, "device": "d",
                                "metrics": {"ssim_cov": 0.8, "score": 0.5}}},
             "null": {"ssim_cov": 0.4}, "floor": {"ssim_cov": 0.9, "converges": False},
             "gt_status": {"mode": "converge", "spp": 64, "shards": 4, "converged": False,
                           "target": 0.98, "estimator": "mean"}, "scene": {"id": "s"}}
    (line,) = cli._entry_lines(point)
    assert floormod.NOT_CONVERGING in line
    assert "not measurements" in str(report.gt_sentence(point))
    point["floor"]["converges"] = True
    assert floormod.NOT_CONVERGING not in cli._entry_lines(point)[0]
    assert "not measurements" not in str(report.gt_sentence(point))
