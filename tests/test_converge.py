"""A ground truth that converges: shards, variance, stopping, median-of-means, dask."""
import os
import signal
import time

import numpy as np
import pytest

from harness import converge as cv

pytestmark = [pytest.mark.mitsuba, pytest.mark.usefixtures("need_mitsuba")]
SPEC = {"scene": "hard-cases:grazing-sun", "particles": 6, "seed": 0, "resolution": [48, 27]}
GT = {"max_depth": 16}


def _shards(tmp_path, seeds, spp, spec=SPEC, gt=GT, sub="s"):
    jobs = [cv.shard_job(spec, gt, s, spp, tmp_path / sub, coverage=i == 0)
            for i, s in enumerate(seeds)]
    return cv.load(cv.run_shards(jobs))


def test_shards_equal_one_render_in_distribution(tmp_path):
    shards = _shards(tmp_path, range(100, 106), 8)             # 6 x 8 spp
    m, v = cv.mean_and_variance(shards)
    other = _shards(tmp_path, range(200, 206), 8, sub="o")      # independent: same law
    m2, v2 = cv.mean_and_variance(other)
    single = _shards(tmp_path, [300], 48, sub="one")[0]         # one render of 48 spp
    assert cv.z_test(m, v, m2, v2, dof=5)["passed"]
    assert cv.z_test(m, v, single, v2, dof=5)["passed"]         # v2: the variance at 48 spp
    changed = dict(SPEC, scene="cloud", particles=300)           # another scene must fail
    bad = _shards(tmp_path, range(400, 406), 8, spec=changed, sub="bad")
    mb, vb = cv.mean_and_variance(bad)
    r = cv.z_test(m, v, mb, vb, dof=5)
    assert not r["passed"] and r["failed_pixels"] > 0


def test_convergence_stops_at_the_target(tmp_path):
    r = cv.converge(SPEC, GT, tmp_path, target=0.9, shard_spp=4, max_spp=1024, batch=2)
    assert r["converged"] and r["floor"]["ssim_droplets"] >= 0.9
    if len(r["history"]) > 1:                                    # not far past it: the round
        assert r["history"][-2]["ssim_droplets"] < 0.9           # before was still below
    r2 = cv.converge(SPEC, GT, tmp_path / "b", target=0.99999, shard_spp=4, max_spp=16, batch=2)
    assert not r2["converged"] and r2["spp"] == 16               # budget ran out: said so


def test_median_of_means_tames_an_injected_firefly():
    rng = np.random.default_rng(0)
    truth = np.full((20, 30, 3), 0.5)
    shards = truth + 0.01 * rng.standard_normal((16, 20, 30, 3))
    shards[5, 10, 10] = 1e4                                     # a firefly in one shard
    mean = cv.mean_and_variance(shards)[0]
    mom = cv.median_of_means(shards)
    assert abs(mean[10, 10, 0] - 0.5) > 100                     # the mean is ruined there
    assert abs(mom[10, 10, 0] - 0.5) < 0.05                     # the median of means is not
    assert np.abs(mom - truth).max() < 0.05


@pytest.mark.slow
def test_local_cluster_matches_local_and_survives_a_killed_worker(tmp_path, monkeypatch):
    local = _shards(tmp_path, range(500, 504), 4, sub="local")
    monkeypatch.setenv("DROPBENCH_GT_CACHE", str(tmp_path / "cache2"))   # no cache sharing
    client = cv.local_client(workers=2)
    try:
        jobs = [cv.shard_job(SPEC, GT, s, 4, tmp_path / "dask") for s in range(500, 504)]
        futs = cv.run_shards(jobs, client)
        assert np.array_equal(cv.load(futs), local)             # same seeds, same means
        # a worker killed mid-run: its shard is retried elsewhere, nothing is lost
        jobs = [cv.shard_job(SPEC, GT, s, 8, tmp_path / "kill") for s in range(600, 606)]
        from distributed import as_completed
        fs = [client.submit(cv._run, j, 600, retries=3, pure=False) for j in jobs]
        time.sleep(1.5)
        pids = client.run(os.getpid)
        os.kill(next(iter(pids.values())), signal.SIGKILL)
        results = [f.result(timeout=300) for f in as_completed(fs)]
        assert len(results) == 6
        assert all((tmp_path / "kill" / f"shard-{s}" / "image.npy").exists()
                   for s in range(600, 606))
    finally:
        client.close()
