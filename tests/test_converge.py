"""A ground truth that converges: shards, variance, stopping, median-of-means, dask."""
import json
import os
import signal
import time

import numpy as np
import pytest

from harness.gt import converge as cv
from harness.gt import floor as floormod
from tests.conftest import SMALL_SUN_TABLE, frozen, run_cli

pytestmark = pytest.mark.mitsuba
GT = {"max_depth": 16, "sun_rays": 1 << 16}   # shards' plumbing: SMALL_SUN_TABLE's table


def grazing(folder):
    return frozen(folder / "scene", "hard-cases:grazing-sun", 6, 0, (48, 27))


def _shards(tmp_path, seeds, spp, spec=None, gt=GT, sub="s"):
    spec = spec or grazing(tmp_path)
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
    changed = frozen(tmp_path / "cloud", "cloud", 300, 0, (48, 27))  # another scene must fail
    bad = _shards(tmp_path, range(400, 406), 8, spec=changed, sub="bad")
    mb, vb = cv.mean_and_variance(bad)
    r = cv.z_test(m, v, mb, vb, dof=5)
    assert not r["passed"] and r["failed_pixels"] > 0


def test_convergence_stops_at_the_target(tmp_path):
    r = cv.converge(grazing(tmp_path), GT, tmp_path, target=0.9, shard_spp=4, max_spp=1024,
                    first_round=2)
    assert r["converged"] and r["floor"]["ssim_droplets"] >= 0.9
    # it took rounds (8 spp: floor 0.81 here), and stopped at the first one past the target
    assert len(r["history"]) >= 2 and r["history"][0]["ssim_droplets"] < 0.9
    assert r["history"][-2]["ssim_droplets"] < 0.9
    r2 = cv.converge(grazing(tmp_path), GT, tmp_path / "b", target=0.99999, shard_spp=4,
                     max_spp=16, first_round=2)
    assert not r2["converged"] and r2["spp"] == 16               # budget ran out: said so


def test_a_round_adds_what_the_floor_predicts_never_more_than_doubling():
    # 512 spp in 64-spp shards at 0.9799 against 0.98: 640 spp, not 1024
    assert cv.next_round(8, 0.9799, 0.98) == 2
    assert cv.next_round(8, 0.95, 0.98) == 8                    # far off: double
    assert cv.next_round(4, 0.961, 0.98) == 4
    assert cv.next_round(8, None, 0.98) == 8                    # no floor yet: double
    for have, floor in ((6, 0.97), (10, 0.979), (3, 0.5)):
        n = cv.next_round(have, floor, 0.98)
        assert 1 <= n <= have and ((have + n) % 2 == 0 or n == have)
        # with the defect falling as 1/N, the new total reaches the target with margin
        assert n == have or (1 - floor) * have / (have + n) <= (1 - 0.98) / 1.1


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
        jobs = [cv.shard_job(grazing(tmp_path), GT, s, 4, tmp_path / "dask")
                for s in range(500, 504)]
        futs = cv.run_shards(jobs, client)
        assert np.array_equal(cv.load(futs), local)             # same seeds, same means
        # a worker killed mid-run: its shard is retried elsewhere, nothing is lost
        jobs = [cv.shard_job(grazing(tmp_path), GT, s, 8, tmp_path / "kill")
                for s in range(600, 606)]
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


def test_batched_shards_equal_single_shard_jobs(tmp_path, monkeypatch):
    seeds = (700, 701, 702)
    jobs = [cv.shard_job(grazing(tmp_path), GT, s, 4, tmp_path / "one", coverage=i == 0)
            for i, s in enumerate(seeds)]
    singles = [cv._run(j, 600)[0] for j in jobs]                # a process per shard
    monkeypatch.setenv("DROPBENCH_GT_CACHE", str(tmp_path / "cache2"))   # render them again
    batched = [cv.shard_job(grazing(tmp_path), GT, s, 4, tmp_path / "batch", coverage=i == 0)
               for i, s in enumerate(seeds)]
    (b,) = cv.batch(batched, 1)
    assert len(b["shards"]) == 3
    assert cv._run(b, 600) == [j["out"] for j in batched]
    assert np.array_equal(cv.load(singles), cv.load([j["out"] for j in batched]))
    runs = [json.loads((tmp_path / "batch" / f"shard-{s}" / "run.json").read_text())
            for s in seeds]
    assert runs[0]["prepare_ms"] > 0 and runs[1]["prepare_ms"] == runs[2]["prepare_ms"] == 0
    assert (tmp_path / "batch" / "shard-700" / "coverage.npy").exists()     # first one only
    assert not (tmp_path / "batch" / "shard-701" / "coverage.npy").exists()


def test_reseed_refuses_a_setting_that_changes_the_scene():
    from backends.mitsuba.backend import MitsubaBackend
    from scenes.generators import generate
    b = MitsubaBackend()
    b.s, b.scene = b.settings({}), generate("cloud", 5, 0, (8, 8))
    b.reseed(b.scene, {**b.s, "seed": 5, "spp": 8})
    assert b.s["seed"] == 5
    with pytest.raises(ValueError, match="geometry"):
        b.reseed(b.scene, {**b.s, "geometry": "exact"})
    with pytest.raises(ValueError, match="scene"):
        b.reseed(generate("cloud", 5, 1, (8, 8)), b.s)


@pytest.mark.gl
def test_run_with_a_converging_gt_says_whether_it_converged(tmp_path):
    common = ("run", "hard-cases:grazing-sun", "--particles", "6", "--resolution", "48x27",
              "--backend", "gl-tess", "--gt-spp", "4", "--no-ablation", *SMALL_SUN_TABLE,
              "--results", tmp_path)
    p = run_cli(*common, "--name", "ok", "--gt-target", "0.9", "--gt-max-spp", "1024")
    assert p.returncode == 0, p.stderr
    pt = json.loads((tmp_path / "ok" / "summary.json").read_text())["point"]
    st = pt["gt_status"]
    assert st["mode"] == "converge" and st["converged"] and st["floor_droplets"] >= 0.9
    assert pt["noise_floor"]["ssim_droplets"] == st["floor_droplets"]
    # shards of plain noise: the floor's defect falls with samples, in the CSV and the line
    assert pt["floor"]["converges"] is True, pt["floor"]
    assert "gt.floor_converges" in (tmp_path / "ok" / "results.csv").read_text().split("\n")[0]
    assert floormod.NOT_CONVERGING not in p.stdout
    assert pt["entries"]["gl-tess"]["metrics"]["ssim"] is not None
    assert st["spp"] == st["shards"] * 4 and pt["gt_entries"][0]["settings"]["spp"] == st["spp"]
    html = (tmp_path / "ok" / "report.html").read_text()
    assert "converged" in html and "NOT converged" not in html
    p = run_cli(*common, "--name", "no", "--gt-target", "0.99999", "--gt-max-spp", "16")
    assert p.returncode == 0, p.stderr
    st = json.loads((tmp_path / "no" / "summary.json").read_text())["point"]["gt_status"]
    assert not st["converged"] and st["spp"] == 16
    assert "NOT converged" in (tmp_path / "no" / "report.html").read_text()
    assert "NOT converged" in p.stdout


def test_bad_gt_target_is_one_line_exit_2(tmp_path):
    p = run_cli("run", "--gt-target", "1.5", "--results", tmp_path)
    assert p.returncode == 2 and p.stderr.count("\n") == 1 and "--gt-target" in p.stderr


def _gt_shards(tmp_path, spec, gt, sub, n=8, spp=16):
    s = _shards(tmp_path, range(900, 900 + n), spp, spec=spec, gt=gt, sub=sub)
    return s, cv.mean_and_variance(s)


def test_dropletpath_agrees_with_volpath_in_distribution(tmp_path):
    """The analytic Beer-Lambert integrator against Mitsuba's volpath with an albedo-0
    medium (same expectation, transmittance sampled): a GT regression test in the sense
    of the z-test. A big absorbing droplet, where the two differ most in variance. Both with
    the sun path traced (volpath has no sun estimator)."""
    close = frozen(tmp_path / "scene", "hard-cases:close-corner", None, 0, (64, 36))
    pt = {**GT, "sun": "pathtraced"}
    dp, (m1, v1) = _gt_shards(tmp_path, close, {**pt, "integrator": "dropletpath"}, "dp")
    vp, (m2, v2) = _gt_shards(tmp_path, close, {**pt, "integrator": "volpath"}, "vp")
    assert cv.z_test(m1, v1, m2, v2, dof=7)["passed"]
    mask = np.load(tmp_path / "dp" / "shard-900" / "coverage.npy") > 0.5
    assert mask.sum() > 100
    d1, d2 = dp[:, mask].mean(axis=1), vp[:, mask].mean(axis=1)     # (shards, 3)
    se = np.sqrt(d1.var(axis=0, ddof=1) / len(d1) + d2.var(axis=0, ddof=1) / len(d2))
    assert np.all(np.abs(d1.mean(0) - d2.mean(0)) < 4 * se), (d1.mean(0), d2.mean(0), se)
    assert v1[mask].sum() < 0.2 * v2[mask].sum()                   # and far less noise
    # power: the same test sees a droplet that absorbs half as much
    clear = tmp_path / "half.toml"
    import dataclasses as dc
    from scenes import io as scene_io
    sc = scene_io.load(close["scene"])
    scene_io.save(dc.replace(sc, material=dc.replace(
        sc.material, absorption=tuple(0.5 * a for a in sc.material.absorption))), clear)
    hp, _ = _gt_shards(tmp_path, {"scene": str(clear)}, {**pt, "integrator": "dropletpath"},
                       "half")
    d3 = hp[:, mask].mean(axis=1)
    assert np.any(np.abs(d3.mean(0) - d2.mean(0)) > 4 * se)


@pytest.mark.gl
def test_knobs_measure_variance_and_mismatch(tmp_path):
    # roughness 0.01 and a 0.5 degree sun are the default material's: their sun tables are
    # the other tests' (a new machine's first run traces each table once)
    p = run_cli("knobs", "hard-cases:grazing-sun", "--particles", "6", "--resolution", "48x27",
                "--sun", "0.5,2", "--roughness", "0.01,0.3", "--shards", "6", "--shard-spp",
                "4", *SMALL_SUN_TABLE, "--results", tmp_path, "--name", "k")
    assert p.returncode == 0, p.stderr
    d = tmp_path / "k"
    rows = json.loads((d / "knobs.json").read_text())["rows"]
    assert {(r["sun_deg"], r["roughness"]) for r in rows} == {(0.5, 0.01), (2, 0.01),
                                                               (0.5, 0.3), (2, 0.3)}
    for r in rows:
        assert 0 < r["floor_mean"] <= 1 and 0 < r["gl_ssim_mom"] <= 1 and r["rel_stderr"] > 0
        assert r["spp"] == 24 and np.isfinite(r["gl_mean_rel_diff"])
    gl = {(r["sun_deg"], r["roughness"]): np.load(d / "points" / f"sun{r['sun_deg']:g}-a"
                                                   f"{r['roughness']:g}" / "gl-tess" / "image.npy")
          for r in rows}
    # GL's physical sun has the disc (the paper's is a delta light: tests/test_gl_sun_physics)
    assert not np.array_equal(gl[(0.5, 0.01)], gl[(2, 0.01)])
    assert not np.array_equal(gl[(0.5, 0.01)], gl[(0.5, 0.3)])   # roughness is GL's too
    assert (d / "knobs.csv").read_text().count("\n") == 5 and (d / "knobs.png").exists()


def test_knobs_bad_list_is_one_line_exit_2(tmp_path):
    p = run_cli("knobs", "--sun", "0.5,-1", "hard-cases", "--results", tmp_path)
    assert p.returncode == 2 and p.stderr.count("\n") == 1 and "--sun" in p.stderr


@pytest.mark.gl
def test_knobs_without_a_droplet_region_say_so(tmp_path):
    p = run_cli("knobs", "hard-cases:subpixel-far", "--particles", "3", "--resolution", "48x27",
                "--sun", "0.5", "--roughness", "0.01", "--shards", "6", "--shard-spp", "1",
                *SMALL_SUN_TABLE, "--results", tmp_path)
    assert p.returncode == 2 and "no droplet region" in p.stderr and "Traceback" not in p.stderr


@pytest.mark.slow
def test_shards_go_only_to_workers_with_the_asked_resources(tmp_path):
    from distributed import Client
    from scenes import InputError
    jobs = [cv.shard_job(grazing(tmp_path), GT, s, 4, tmp_path / "r") for s in range(800, 803)]
    plain = cv.local_client(workers=1)
    try:
        with pytest.raises(InputError, match="GPU=1"):         # nobody offers it: said so
            cv.run_shards(jobs, plain, resources={"GPU": 1})
    finally:
        plain.close()
    gpu = Client(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None,
                 resources={"GPU": 1})
    try:
        assert cv.workers(gpu, {"GPU": 1}) == 2
        with pytest.raises(InputError):
            cv.workers(gpu, {"GPU": 2})                            # each offers one only
        dirs = cv.run_shards(jobs, gpu, resources={"GPU": 1})
        assert all((tmp_path / "r" / f"shard-{s}" / "image.npy").exists() for s in range(800, 803))
        assert len(dirs) == 3
    finally:
        gpu.close()


def test_bad_task_resources_are_one_line_exit_2(tmp_path):
    p = run_cli("gt", "hard-cases", "--resolution", "32x18", "--task-resources", "GPU",
                "--results", tmp_path)
    assert p.returncode == 2 and p.stderr.count("\n") == 1 and "--task-resources" in p.stderr
