"""The regression workflow: a planted regression is caught, two runs of the same code are
not flagged, and a baseline of another device is refused."""
import json

import pytest

from harness.regress import bench
from scenes import InputError

pytestmark = pytest.mark.gl
SELECT = "(test_gl and tess and spray and 1e4 and cascade) or test_control"


KW = dict(threshold=0.2, alpha=0.01, rounds=7, warmup=1, select=SELECT)
# threshold 20 %: switching the cascade off costs about 2x on tire spray 10^4 with 4 layers
# (see the culling table)


@pytest.mark.serial        # baseline and compare back to back: a quiet machine, as documented
def test_a_seeded_regression_is_caught_against_the_baseline(tmp_path):
    s0, st0 = bench.bench(save_baseline=True, root=tmp_path, **KW)
    assert st0 == 0 and (tmp_path / s0["device_id"] / "baseline.json").exists()
    s2, st2 = bench.bench(do_compare=True, env_extra={"DROPBENCH_SEED_REGRESSION": "no-culling"},
                          root=tmp_path, **KW)
    names = [r["name"] for r in s2["rows"]]
    assert len(names) == 1 and "cascade" in names[0]
    assert st2 == 1 and s2["rows"][0]["verdict"] == "REGRESSION", s2["rows"]
    assert s2["rows"][0]["ratio"] > 1.2 and s2["rows"][0]["p"] < 0.01
    with open(s2["run"]) as f:
        run = json.load(f)
    extra = [b for b in run["benchmarks"] if "cascade" in b["name"]][0]["extra_info"]
    assert extra["device"] and extra["droplets"] == 10_000 and extra["primitives"] > 0


@pytest.mark.slow          # a timing statement about the machine, not the code: on a shared CI
@pytest.mark.serial        # host one back-to-back run of unchanged code came out 1.6x slower
def test_same_code_back_to_back_is_not_flagged(tmp_path):
    """The baseline workflow's false positive on a quiet machine (the interleaved gate,
    `--against`, is the one for shared machines; its error rates are measured below)."""
    s0, st0 = bench.bench(save_baseline=True, root=tmp_path, **KW)
    s1, st1 = bench.bench(do_compare=True, root=tmp_path, **KW)
    assert st0 == 0 and st1 == 0, s1["rows"]


def test_refuses_another_devices_baseline(tmp_path):
    kw = dict(rounds=5, warmup=0, select="test_control", root=tmp_path)
    s0, _ = bench.bench(save_baseline=True, **kw)
    base = tmp_path / s0["device_id"] / "baseline.json"
    doc = json.loads(base.read_text())
    doc["dropbench_device"]["gl"] = "NVIDIA H100 | OpenGL 4.6"
    base.write_text(json.dumps(doc))
    with pytest.raises(InputError, match="another device"):
        bench.bench(do_compare=True, **kw)


def test_a_rounds_alpha_pair_that_cannot_reach_significance_is_refused(tmp_path):
    from tests.conftest import run_cli
    p = run_cli("bench", "--compare", "--rounds", "3", "--results", tmp_path)
    assert p.returncode == 2 and p.stderr.count("\n") == 1, p.stderr
    assert "--rounds" in p.stderr and "never reach p < 0.01" in p.stderr and "5" in p.stderr
    assert bench.min_p(3) == pytest.approx(0.05) and bench.min_p(5) < 0.01


def test_a_changed_image_is_reported_apart_from_speed_and_can_be_accepted(tmp_path):
    kw = dict(rounds=2, warmup=0, alpha=0.5, threshold=10,   # speed cannot decide here
              select="test_gl and tess and spray and 1e3 and none",
              root=tmp_path)
    bench.bench(save_baseline=True, **kw)
    s, st = bench.bench(do_compare=True, **kw)
    assert st == 0 and [r["image"] for r in s["rows"]] == ["same"], s["rows"]
    tint = {"DROPBENCH_SEED_REGRESSION": "tint"}
    s, st = bench.bench(do_compare=True, env_extra=tint, **kw)
    assert st == 1 and s["rows"][0]["image"] == "changed" and s["rows"][0]["image_ssim"] < 0.999
    assert s["rows"][0]["verdict"] != "REGRESSION"          # speed is judged apart
    s, st = bench.bench(do_compare=True, env_extra=tint, accept_image=True, **kw)
    assert st == 0 and s["accepted_images"] == [s["rows"][0]["name"]]
    s, st = bench.bench(do_compare=True, env_extra=tint, **kw)     # now it is the baseline's
    assert st == 0 and s["rows"][0]["image"] == "same"
    runs = sorted((tmp_path / s["device_id"] / "history").glob("*.json"))
    assert len(runs) == 5


def test_history_marks_a_lasting_step_not_one_noisy_run():
    from harness.regress.history import steps
    assert steps([10, 10.5, 9.8, 20, 21, 19.5], 0.2) == [3]
    assert steps([10, 10, 25, 10, 10], 0.2) == []              # one outlier, not a step
    assert steps([10, 10, 10, 5], 0.2) == [3]                  # the last run counts


def test_bootstrap_interval_and_verdicts():
    from harness.regress.ab import geometric_ci, verdict
    g, lo, hi = geometric_ci([1.5, 1.52, 1.48, 1.51, 1.49, 1.5])
    assert 1.48 < lo < g < hi < 1.52
    assert verdict(lo, hi, 0.2) == "REGRESSION"
    g, lo, hi = geometric_ci([0.9, 1.3, 1.0, 1.1, 0.95])
    assert verdict(lo, hi, 0.2) == "same"
    assert verdict(0.5, 0.7, 0.2) == "faster"


AGAINST = ["bench", "--against", "HEAD", "-k", "test_gl and impostor and cloud and 1e3 and none",
           "--pairs", "5", "--rounds", "2", "--warmup", "0", "--threshold", "4"]
#            (the false-positive rate is the slow test's job)


def _remove_worktrees(results):
    import subprocess
    for wt in (results / "worktrees").glob("*"):
        subprocess.run(["git", "worktree", "remove", "--force", str(wt)], cwd=bench.REPO,
                       capture_output=True)


def test_against_a_revision_from_the_cli_prints_one_json_document(tmp_path):
    """`bench --against HEAD` (this checkout against its own commit): a table of ratios with
    intervals, nothing but the JSON on stdout with --json; a revision that does not exist is
    one line, exit 2."""
    from tests.conftest import run_cli
    try:
        p = run_cli("--json", *AGAINST, "--results", tmp_path)
        assert p.returncode == 0, p.stderr
        doc = json.loads(p.stdout)                       # the whole stdout is one document
        (row,) = doc["rows"]
        assert row["pairs"] == 5 and row["lo"] <= row["ratio"] <= row["hi"]
        assert row["verdict"] == "same" and row["image"] == "same", row
        p = run_cli("bench", "--against", "no-such-ref", "--results", tmp_path)
        assert p.returncode == 2 and p.stderr.startswith("error: --against:")
    finally:
        _remove_worktrees(tmp_path)


@pytest.mark.slow          # a second interleaved A/B run (10 processes, ~70 s here)
def test_against_a_revision_prints_a_table_and_reuses_its_worktree(tmp_path):
    from tests.conftest import run_cli
    try:
        for _ in range(2):
            p = run_cli(*AGAINST, "--results", tmp_path)
            assert p.returncode == 0 and "interval" in p.stdout and "A/B" in p.stdout, p.stderr
        assert len(list((tmp_path / "worktrees").iterdir())) == 1
    finally:
        _remove_worktrees(tmp_path)


ERROR_RATE_SELECT = "test_gl and 1e3"          # 8 GL benchmarks, about 20 ms a frame each


@pytest.mark.slow
def test_measured_error_rates_of_the_interleaved_gate(tmp_path):
    """`--against HEAD` on unchanged code, three times: at most 1 false positive in 20
    benchmark comparisons (24 here); with a regression planted in A's GL render path (a sleep
    making each frame 1.5x and 2x as long), at least 19 in 20 caught. Writes the counts to
    DROPBENCH_ERROR_RATES (a JSON file) when set, for the record."""
    import os
    from harness.regress import ab
    runs = {"unchanged": {}, "slow:1.5": {"DROPBENCH_SEED_REGRESSION": "slow:1.5"},
            "slow:2": {"DROPBENCH_SEED_REGRESSION": "slow:2"}}
    counts = {}
    try:
        for name, env in runs.items():
            flagged, total, ratios = 0, 0, []
            for rep in range(3):
                s, _ = ab.against("HEAD", ERROR_RATE_SELECT, pairs=10, rounds=3, warmup=1,
                                  root=tmp_path, env_a=env, seed=rep)
                flagged += sum(r["verdict"] == "REGRESSION" for r in s["rows"])
                total += len(s["rows"])
                ratios += [round(r["ratio"], 3) for r in s["rows"]]
            counts[name] = {"flagged": flagged, "comparisons": total, "ratios": ratios}
    finally:
        _remove_worktrees(tmp_path)
    if os.environ.get("DROPBENCH_ERROR_RATES"):
        with open(os.environ["DROPBENCH_ERROR_RATES"], "w") as f:
            json.dump({"device": bench.device_fingerprint(), **counts}, f, indent=1)
    u = counts["unchanged"]
    assert u["comparisons"] >= 20 and u["flagged"] / u["comparisons"] <= 1 / 20, counts
    for name in ("slow:1.5", "slow:2"):
        c = counts[name]
        assert c["flagged"] / c["comparisons"] >= 19 / 20, counts
