"""The accuracy figures are measurements: an image without droplets scores ~0, a second render
of the reference scores near 1 and far above the null, a one-pixel shift is seen per droplet,
the floor estimator predicts what a GT scores against a much longer one, the ablation GTs equal
the full one where nothing is removed, and the error split sums to the total."""
import dataclasses as dc
import json
from pathlib import Path

import numpy as np
import pytest

from harness.gt import converge as cv
from harness.score import droplet_metrics as dm
from harness.gt import floor as floormod
from harness.gt import reference as gtref
from scenes import Droplets, io
from tests.conftest import SMALL_SUN_TABLE, frozen, run_cli

pytestmark = [pytest.mark.gl, pytest.mark.mitsuba]
SPP = "128"
# shard settings; the orders table of 2^16 rays: these tests compare GT noise, not its light
SHARD = {"max_depth": 16, "sun_rays": 1 << 16}


def _run(tmp_path, particles, res="320x180", name="r", *extra, scene="tire-spray"):
    p = run_cli("run", scene, "--particles", particles, "--resolution", res,
                "--backend", "gl-impostor", "--set", "frames=1", "--gt-spp", SPP,
                *SMALL_SUN_TABLE, "--results", tmp_path, "--name", name, *extra)
    assert p.returncode == 0, p.stderr
    return tmp_path / name


def _score(run, img, tmp_path, name):
    f = tmp_path / f"{name}.npy"
    np.save(f, np.asarray(img, np.float32))
    p = run_cli("--json", "score", run, f)
    assert p.returncode == 0, p.stderr
    return json.loads(p.stdout)["metrics"]


def _render_gl_null(run, tmp_path):
    """A null image from another renderer: the run's scene with its one droplet put behind
    the camera, drawn by gl-impostor (a user's image, through the CLI)."""
    s = io.load(run / "scene.toml")
    cam = np.asarray(s.camera.position)
    behind = cam + 5 * (cam - np.asarray(s.camera.target))
    f, _ = io.save(dc.replace(s, droplets=Droplets(behind[None], [1e-3])), tmp_path / "n.toml")
    out = tmp_path / "gl-null"
    p = run_cli("render", f, "--backend", "gl-impostor", "--set", "frames=1", "--out", out)
    assert p.returncode == 0, p.stderr
    return np.load(out / "image.npy")


def _render_seed(run, tmp_path, seed):
    out = tmp_path / f"seed{seed}"
    p = run_cli("render", run / "scene.toml", "--backend", "mitsuba", "--set", f"spp={SPP}",
                "--set", f"seed={seed}", "--set", "coverage_spp=0",
                "--set", f"sun_rays={SHARD['sun_rays']}", "--out", out)
    assert p.returncode == 0, p.stderr
    return np.load(out / "image.npy")


@pytest.fixture(scope="module")
def run_1000(tmp_path_factory):
    """One run of tire spray 10^3 (320x180, no split) for the tests that only score against it."""
    return _run(tmp_path_factory.mktemp("run1000"), "1000", "320x180", "r", "--no-ablation")


@pytest.mark.parametrize("particles", ["1000",       # denser sprays: the same checks, slow
                                       pytest.param("10000", marks=pytest.mark.slow),
                                       pytest.param("100000", marks=pytest.mark.slow)])
def test_null_fails_a_second_reference_passes_a_shift_is_seen(particles, tmp_path, request):
    run = (request.getfixturevalue("run_1000") if particles == "1000"
           else _run(tmp_path, particles, "320x180", "r", "--no-ablation"))
    point = json.loads((run / "point.json").read_text())
    null_scores = point["null"]
    assert null_scores["per_droplet"]["median"] == pytest.approx(1.0)
    gl_null = _score(run, _render_gl_null(run, tmp_path), tmp_path, "gl-null")
    assert gl_null["score"] <= 0.05, gl_null                # drawing nothing scores ~0
    seed = np.load(run / "gt-seed1" / "image.npy")         # the run's own second seed
    second = _score(run, seed, tmp_path, "second")
    assert second["score"] > gl_null["score"] + 0.3
    assert second["per_droplet"]["median"] < 0.6 * gl_null["per_droplet"]["median"]
    shifted = _score(run, np.roll(seed, 1, axis=1), tmp_path, "shifted")
    assert shifted["per_droplet"]["median"] > 1.8 * second["per_droplet"]["median"]
    assert shifted["score"] < second["score"]


def test_a_second_reference_scores_what_the_floor_predicts(tmp_path):
    """Without sun glints (whose seed-to-seed spread is large at low spp: 0.919-0.939 raw at
    32 spp here) a second GT of the same spp scores what the fit predicts for it: the
    reference's defect g twice instead of once."""
    s = io.scene_from_arg("tire-spray", 1000, 0, (320, 180))
    f, _ = io.save(dc.replace(s, sun=dc.replace(s.sun, irradiance=(0.0, 0.0, 0.0))),
                   tmp_path / "sunoff.toml")
    run = _run(tmp_path, "1000", "320x180", "r", "--no-ablation", scene=str(f))
    point = json.loads((run / "point.json").read_text())
    # an independent GT of the same spp differs from the reference by u = 1/1 + 1/1
    s_null, f = point["null"]["ssim_cov"], point["floor"]["fit"]["ssim_cov"]
    expect = (1 - floormod.defect(f, 2) - s_null) / (point["floor"]["ssim_cov"] - s_null)
    second = _score(run, _render_seed(run, tmp_path, 7), tmp_path, "second")
    assert second["score"] == pytest.approx(expect, abs=0.1), (second["score"], expect)
    assert second["score"] > 0.5


def test_floor_predicts_the_score_against_a_much_longer_reference(tmp_path):
    """64-spp GTs (8 shards) of one large droplet: their predicted floors against the scores
    they get against a 1024-spp reference of the same scene (the half-vs-half floor is far
    off). One GT's score is a draw with a spread of 0.01 (measured over 8 seed sets, with
    stratified pixels as without), as large as the tolerance, so the prediction is judged on
    the mean of 8 disjoint GTs (spread 0.0035). That mean is optimistic: the GTs score 0.011
    below their floors here (0.008 over 8 other seed sets, unstratified alike), so the bound
    is 0.015, and 0.01 for FLIP."""
    ref = frozen(tmp_path / "scene", "hard-cases:close-corner", None, 0, (64, 36))
    per, sets = 8, 8                                # shards a GT, GTs
    jobs = [cv.shard_job(ref, SHARD, 1000 + i, 8, tmp_path / "s",
                         coverage=i == 0) for i in range(per * sets + 128)]
    dirs = cv.run_shards(jobs)
    shards = cv.load(dirs)
    cov = np.load(Path(dirs[0]) / "coverage.npy")
    long = shards[per * sets:].mean(axis=0)
    gap = {"ssim_cov": [], "flip_cov": []}
    for k in range(sets):
        test = shards[per * k:per * (k + 1)]
        pred = floormod.predicted_floor(test, cov)
        meas = dm.region_scores(test.mean(axis=0), long, cov)
        # against the long reference the test GT also meets that one's (16x smaller) noise
        vs_long = {m: floormod.defect(pred["fit"][m], 1 / per + 1 / 128)
                   for m in ("ssim_cov", "flip_cov")}
        gap["ssim_cov"].append(meas["ssim_cov"] - (1 - vs_long["ssim_cov"]))
        gap["flip_cov"].append(meas["flip_cov"] - vs_long["flip_cov"])
    assert abs(np.mean(gap["ssim_cov"])) < 0.015, gap["ssim_cov"]
    assert abs(np.mean(gap["flip_cov"])) < 0.01, gap["flip_cov"]
    assert max(map(abs, gap["ssim_cov"])) < 0.04, gap["ssim_cov"]   # no draw far off
    # the last GT: the half-against-half floor it replaced was pessimistic
    half = dm.region_scores(test[0::2].mean(axis=0), test[1::2].mean(axis=0), cov)
    assert meas["ssim_cov"] - half["ssim_cov"] > 0.05


@pytest.mark.slow
def test_floor_predicts_tire_spray_without_the_sun(tmp_path):
    s = io.scene_from_arg("tire-spray", 1000, 0, (160, 90))
    s = dc.replace(s, sun=dc.replace(s.sun, irradiance=(0.0, 0.0, 0.0)))
    ref = {"scene": str(io.freeze(s, tmp_path / "scene")), "scene_id": s.id}
    dirs = cv.run_shards([cv.shard_job(ref, SHARD, 1000 + i, 16, tmp_path / "s",
                                       coverage=i == 0) for i in range(72)])
    shards = cv.load(dirs)
    cov = np.load(Path(dirs[0]) / "coverage.npy")
    pred = floormod.predicted_floor(shards[:8], cov)
    meas = dm.region_scores(shards[:8].mean(axis=0), shards[8:].mean(axis=0), cov)
    assert 1 - floormod.defect(pred["fit"]["ssim_cov"], 1 / 8 + 1 / 64) == pytest.approx(
        meas["ssim_cov"], abs=0.01)


def _shards(tmp_path, ref, ablation, sub, n=6, spp=16):
    dirs = cv.run_shards([cv.shard_job(ref, {**SHARD, "ablation": ablation},
                                       2000 + i, spp, tmp_path / sub, coverage=i == 0)
                          for i in range(n)])
    return cv.mean_and_variance(cv.load(dirs))


def test_ablation_gts_equal_the_full_one_where_nothing_is_removed(tmp_path):
    # no occluders: envonly is the full GT; one droplet and no occluders: so is isolated
    cloud = frozen(tmp_path / "cloud", "cloud", 40, 0, (48, 27))
    (m, v), (me, ve) = (_shards(tmp_path, cloud, a, f"c-{a}") for a in ("none", "envonly"))
    assert cv.z_test(m, v, me, ve, dof=5)["passed"]
    s = io.scene_from_arg("hard-cases:close-corner", None, 0, (48, 27))
    one = {"scene": str(io.freeze(dc.replace(s, occluders=()), tmp_path / "one")),
           "scene_id": dc.replace(s, occluders=()).id}
    (m, v), (mi_, vi) = (_shards(tmp_path, one, a, f"o-{a}") for a in ("none", "isolated"))
    assert cv.z_test(m, v, mi_, vi, dof=5)["passed"]
    # and they do remove something where there is something to remove: droplets in front
    # of the red body refract it in the full GT, the sky in envonly (droplet-region mean,
    # per shard, against 4 standard errors)
    spray = frozen(tmp_path / "spray", "tire-spray", 2000, 0, (96, 54))
    full, env = (cv.load(cv.run_shards([cv.shard_job(spray, {**SHARD, "ablation": a},
                                                     2000 + i, 16, tmp_path / f"s-{a}",
                                                     coverage=i == 0) for i in range(6)]))
                 for a in ("none", "envonly"))
    region = np.load(tmp_path / "s-none" / "shard-2000" / "coverage.npy") > 0
    d1, d2 = full[:, region].mean(axis=1), env[:, region].mean(axis=1)     # (shards, 3)
    se = np.sqrt(d1.var(axis=0, ddof=1) / 6 + d2.var(axis=0, ddof=1) / 6)
    assert np.any(np.abs(d1.mean(0) - d2.mean(0)) > 4 * se), (d1.mean(0), d2.mean(0), se)


def test_the_error_split_sums_to_the_total_and_is_in_the_report(tmp_path):
    args = ("run", "tire-spray", "--particles", "500", "--resolution", "96x54",
            "--backend", "gl-tess", "--backend", "gl-impostor",          # the split's two
            "--set", "frames=1", "--gt-spp", "8", *SMALL_SUN_TABLE, "--results", tmp_path)
    p = run_cli(*args, "--name", "s")
    assert p.returncode == 0, p.stderr
    point = json.loads((tmp_path / "s" / "point.json").read_text())
    split = point["error_split"]
    assert set(split["entries"]) == {"gl-tess", "gl-impostor"}
    for name, parts in split["entries"].items():
        total = sum(parts[k] for k in ("tessellation", "coverage", "shading_lod",
                                       "local_scene", "droplet_droplet", "model_and_glints",
                                       "gt_noise"))
        assert total == pytest.approx(parts["total"], abs=1e-9), name
        assert parts["total"] == pytest.approx(
            1 - point["entries"][name]["metrics"]["ssim_cov"], abs=1e-9)
    html = (tmp_path / "s" / "report.html").read_text()
    assert "Error split" in html and 'alt="error split"' in html and "droplet score" in html
    assert "droplet score" in p.stdout and "shading level of detail" in html
    # the level of detail's part: the supersampled reference again, every pixel fully shaded
    assert split["references"]["hi_full"] == "gl-impostor-ss8-lod0"
    full = json.loads((tmp_path / "s" / "gl-impostor-ss8-lod0" / "run.json").read_text())
    assert full["settings"]["shade_lod_px"] == 0 and full["settings"]["supersample"] == 8
    assert not np.array_equal(np.load(tmp_path / "s" / "gl-impostor-ss8" / "image.npy"),
                              np.load(tmp_path / "s" / "gl-impostor-ss8-lod0" / "image.npy"))
    # a folder scored before the part existed still makes a report (the part as a dash)
    summary = tmp_path / "s" / "summary.json"
    old = json.loads(summary.read_text())
    for parts in old["point"]["error_split"]["entries"].values():
        parts["model_and_glints"] += parts.pop("shading_lod")
    summary.write_text(json.dumps(old))
    p = run_cli("report", tmp_path / "s")
    assert p.returncode == 0, p.stderr
    assert "shading level of detail</th>" in (tmp_path / "s" / "report.html").read_text()
    # GL without the level of detail: nothing to remove, the part is 0 and not rendered
    p = run_cli(*args, "--set", "shade_lod_px=0", "--name", "nolod")
    assert p.returncode == 0, p.stderr
    split = json.loads((tmp_path / "nolod" / "point.json").read_text())["error_split"]
    assert "hi_full" not in split["references"] and \
        not (tmp_path / "nolod" / "gl-impostor-ss8-lod0").exists()
    assert all(parts["shading_lod"] == 0 for parts in split["entries"].values())
    # GL that renders what an ablation GT removes: no split (its parts would be negative),
    # no references rendered for it, and the report says why (the GT comes from the cache)
    p = run_cli(*args, "--set", "gl-impostor.local_env=trace", "--set", "interdroplet=medium",
                "--name", "modelled")
    assert p.returncode == 0, p.stderr
    split = json.loads((tmp_path / "modelled" / "point.json").read_text())["error_split"]
    assert set(split) == {"why_not"} and "local_env=trace, interdroplet=medium" in \
        split["why_not"], split
    assert not any((tmp_path / "modelled" / d).exists()
                   for d in ("gt-envonly", "gt-isolated", "gl-impostor-ss8"))
    html = (tmp_path / "modelled" / "report.html").read_text()
    assert "No error split: gl-impostor renders what the ablation" in html


def test_mom_far_from_the_mean_is_refused_as_the_reference():
    rng = np.random.default_rng(1)
    mean = np.full((4, 4, 3), 1.0)
    r = {"mean": mean, "median_of_means": mean * 0.9, "coverage": rng.random((4, 4))}
    assert gtref.mom_bias(r) == pytest.approx(-0.1)
    assert abs(gtref.mom_bias({**r, "median_of_means": mean * 0.99})) < gtref.MOM_MAX_BIAS


def test_score_rejects_bad_images(run_1000, tmp_path):
    run = run_1000
    np.save(tmp_path / "small.npy", np.zeros((10, 10, 3)))
    np.save(tmp_path / "nan.npy", np.full((180, 320, 3), np.nan))
    for img in ("small.npy", "nan.npy", "missing.npy"):
        p = run_cli("score", run, tmp_path / img)
        assert p.returncode == 2 and p.stderr.count("\n") == 1, p.stderr
    p = run_cli("--json", "score", run, run / "gl-impostor" / "image.exr")
    assert p.returncode == 0, p.stderr
    ours = json.loads((run / "point.json").read_text())["entries"]["gl-impostor"]["metrics"]
    theirs = json.loads(p.stdout)["metrics"]
    assert theirs["ssim_cov"] == pytest.approx(ours["ssim_cov"])   # the run's own figure
