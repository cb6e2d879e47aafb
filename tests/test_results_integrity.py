"""Results you can trust: runs never collide or escape --results, a folder is resumed only by
the same arguments (failed entries rendered again), the GT cache serves only intact entries,
no worker outlives its run, result files are readable, run folders can be moved, and an
installed (non-editable) dropbench renders."""
import json
import os
import shutil
import signal
import subprocess
import sys
import time
import zipfile
from pathlib import Path

import numpy as np
import pytest

from harness.run import folders
from harness.jobs import cache as gt_cache
from tests.conftest import SMALL_SUN_TABLE, frozen, run_cli

ROOT = Path(__file__).resolve().parents[1]
TINY = ["--particles", "60", "--resolution", "48x27", "--set", "warmup=0", "--set", "frames=1"]
IMP = ["--backend", "gl-impostor"]


def _summary(d):
    return json.loads((d / "summary.json").read_text())


@pytest.mark.gl
def test_sweep_folders_depend_on_scene_args_not_flag_order(tmp_path):
    def sweep(*extra):
        p = run_cli("--json", "sweep", "cloud", *TINY, *IMP, "--no-gt", "--results", tmp_path,
                    *extra)
        assert p.returncode == 0, p.stderr
        return Path(json.loads(p.stdout)["sweep"]).name
    a = sweep("--grid", "frames=1,2", "--grid", "warmup=0")
    b = sweep("--grid", "warmup=0", "--grid", "frames=1,2")
    c = sweep("--grid", "frames=1,2", "--grid", "warmup=0", "--particles", "80")
    d = sweep("--grid", "frames=1,2", "--grid", "warmup=0", "--seed", "3")
    e = sweep("--grid", "frames=1,2", "--grid", "warmup=0", "--resolution", "40x30")
    assert a == b and len({a, c, d, e}) == 4
    counts = {json.loads(p.read_text())["entries"]["gl-impostor"]["scene"]["droplets"]
              for p in (tmp_path / c).glob("points/*/point.json")}
    assert counts == {80}


@pytest.mark.gl
def test_run_name_is_resumed_only_by_the_same_arguments(tmp_path):
    args = ["run", "cloud", *TINY, *IMP, "--no-gt", "--results", tmp_path, "--name", "x"]
    assert run_cli(*args).returncode == 0
    first = (tmp_path / "x" / "gl-impostor" / "run.json").read_text()
    p = run_cli(*args)                                           # same: resumed, kept
    assert p.returncode == 0 and "resumed" in p.stderr
    assert (tmp_path / "x" / "gl-impostor" / "run.json").read_text() == first
    for other in (["--particles", "61"], ["--set", "frames=2"], ["--seed", "2"]):
        p = run_cli(*args, *other)
        assert p.returncode == 2 and "other arguments" in p.stderr, p.stderr
    assert (tmp_path / "x" / "gl-impostor" / "run.json").read_text() == first


@pytest.mark.gl
def test_failed_entries_are_rendered_again_on_resume(tmp_path):
    args = ["sweep", "cloud", *TINY, *IMP, "--backend", "gl-tess", "--no-gt", "--grid",
            "frames=1", "--results", tmp_path, "--name", "s"]
    env = dict(os.environ, DROPBENCH_FAULT="gl-tess:exit")
    p = subprocess.run([sys.executable, "-m", "harness.cli", *map(str, args)], env=env,
                       capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    pt = tmp_path / "s" / "points" / "frames=1" / "point.json"
    rec = json.loads(pt.read_text())
    assert rec["entries"]["gl-tess"]["status"] == "failed"
    kept = (tmp_path / "s" / "points" / "frames=1" / "gl-impostor" / "run.json").read_text()
    assert run_cli(*args).returncode == 0
    rec = json.loads(pt.read_text())
    assert rec["entries"]["gl-tess"]["status"] == "ok"
    assert (tmp_path / "s" / "points" / "frames=1" / "gl-impostor" / "run.json").read_text() \
        == kept                                                  # the ok entry was kept
    pt.write_text("{ damaged")                                   # a broken record is redone
    p = run_cli(*args)
    assert p.returncode == 0 and "unreadable" in p.stderr
    assert json.loads(pt.read_text())["entries"]["gl-tess"]["status"] == "ok"


@pytest.mark.gl
@pytest.mark.mitsuba
def test_a_crashed_gt_worker_fails_both_seeds_and_the_run_goes_on(tmp_path):
    """The GT's two seeds render in one worker: when it dies, both entries say why, the
    backends are still scored where they can be (not here: no reference), and a resume
    renders the GT again."""
    args = ["run", "cloud", *TINY, *IMP, "--gt-spp", "2", "--no-ablation", *SMALL_SUN_TABLE,
            "--results", tmp_path, "--name", "r"]
    env = dict(os.environ, DROPBENCH_FAULT="mitsuba:abort")
    p = subprocess.run([sys.executable, "-m", "harness.cli", *map(str, args)], env=env,
                       capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    point = _summary(tmp_path / "r")["point"]
    assert [(g["dir"], g["status"]) for g in point["gt_entries"]] == \
        [("gt-seed0", "failed"), ("gt-seed1", "failed")]
    assert all("SIGABRT" in g["reason"] for g in point["gt_entries"])
    assert point["entries"]["gl-impostor"]["status"] == "ok"
    assert run_cli(*args).returncode == 0
    point = _summary(tmp_path / "r")["point"]
    assert [g["status"] for g in point["gt_entries"]] == ["ok", "ok"]
    assert point["entries"]["gl-impostor"]["metrics"]["ssim"] is not None


@pytest.mark.gl
def test_two_runs_in_the_same_second_get_two_folders(tmp_path):
    a, b = folders.fresh(tmp_path, "s"), folders.fresh(tmp_path, "s")
    assert a != b and a.is_dir() and b.is_dir()
    procs = [subprocess.Popen([sys.executable, "-m", "harness.cli", "--json", "run", "cloud",
                               *TINY, *IMP, "--no-gt", "--results", str(tmp_path / "r")],
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
             for _ in range(2)]
    outs = [json.loads(p.communicate()[0])["run"] for p in procs]
    assert outs[0] != outs[1]
    for o in outs:
        assert _summary(Path(o))["point"]["entries"]["gl-impostor"]["status"] == "ok"


@pytest.mark.gl
def test_names_stay_inside_results(tmp_path):
    f = tmp_path / "evil.toml"
    p = run_cli("scene", "new", "cloud", "--particles", "30", "--out", f)
    assert p.returncode == 0, p.stderr
    f.write_text(f.read_text().replace('name = "cloud"', 'name = "../../escaped"'))
    res = tmp_path / "deep" / "results"
    p = run_cli("--json", "run", f, *IMP, "--no-gt", "--set", "frames=1", "--results", res)
    assert p.returncode == 0, p.stderr
    run = Path(json.loads(p.stdout)["run"]).resolve()
    assert run.parent == res.resolve()
    assert not list(tmp_path.glob("escaped*")) and not list((tmp_path / "deep").glob("esc*"))
    assert folders.slug("../../x/y") == "_x_y" and folders.slug("/abs") == "_abs"


def _mitsuba_render(out, spp=2):
    p = run_cli("render", "hard-cases:ior-low", "--particles", "3", "--resolution", "32x18",
                "--backend", "mitsuba", "--set", f"spp={spp}", "--set", "coverage_spp=1",
                "--set", "sun_rays=65536", "--out", out)
    assert p.returncode == 0, p.stderr
    return json.loads((out / "run.json").read_text()), p.stderr


@pytest.fixture(scope="module")
def stored_gt(tmp_path_factory):
    """One GT render and its cache entry (a miss, then an intact hit), which each damage case
    below starts from a copy of."""
    base = tmp_path_factory.mktemp("stored-gt")
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("DROPBENCH_GT_CACHE", str(base / "gt-cache"))
        r, _ = _mitsuba_render(base / "a")
        assert r["cache_hit"] is False
        r2, _ = _mitsuba_render(base / "b")
        assert r2["cache_hit"] is True                           # intact: served
    return base, r["cache_key"]


@pytest.mark.parametrize("damage", ["truncate", "zero", "run.json", "manifest", "delete"])
@pytest.mark.mitsuba
def test_a_damaged_gt_cache_entry_is_rendered_again(damage, stored_gt, tmp_path):
    base, key = stored_gt
    shutil.copytree(base / "gt-cache", gt_cache.root())          # this test's own cache
    entry = gt_cache.root() / key
    img = entry / "image.npy"
    if damage == "truncate":
        img.write_bytes(img.read_bytes()[:200])
    elif damage == "zero":
        a = np.load(img)
        np.save(img, np.zeros_like(a))
    elif damage == "run.json":
        (entry / "run.json").write_text("{")
    elif damage == "manifest":
        (entry / "manifest.json").unlink()
    else:
        img.unlink()
    r3, err = _mitsuba_render(tmp_path / "c")
    assert r3["cache_hit"] is False and "damaged" in err and err.count("\n") == 1, err
    assert np.array_equal(np.load(tmp_path / "c" / "image.npy"),
                          np.load(base / "a" / "image.npy"))         # re-rendered, same seed
    r4, _ = _mitsuba_render(tmp_path / "d")
    assert r4["cache_hit"] is True                               # and stored again, intact


def test_a_failed_cache_write_leaves_nothing(tmp_path, monkeypatch):
    out = tmp_path / "job"
    out.mkdir()
    np.save(out / "image.npy", np.ones((4, 4, 3), np.float32))
    (out / "run.json").write_text("{}")

    def broken(src, dst, **kw):
        Path(dst).mkdir(parents=True)
        (Path(dst) / "half").write_text("x")
        raise OSError(28, "No space left on device")
    monkeypatch.setattr(gt_cache.shutil, "copytree", broken)
    gt_cache.store("k1", out)
    assert not list(gt_cache.root().glob(".*")) and gt_cache.lookup("k1") is None


def _children(pid):
    kids = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid:
            kids.append(int(stat.parent.name))
    return kids


def _alive(pid):
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


def _workers(pid):
    """The harness.jobs.worker processes started by pid."""
    out = []
    for k in _children(pid):
        try:
            if b"harness.jobs.worker" in Path(f"/proc/{k}/cmdline").read_bytes():
                out.append(k)
        except OSError:
            pass
    return out


@pytest.mark.gl
@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGKILL])
def test_a_stopped_run_leaves_no_worker(sig, tmp_path):
    env = dict(os.environ, DROPBENCH_FAULT="gl-impostor:hang")
    log = tmp_path / "stderr.txt"
    with open(log, "w") as err:
        p = subprocess.Popen([sys.executable, "-m", "harness.cli", "run", "cloud", *TINY, *IMP,
                              "--no-gt", "--results", str(tmp_path / "results")], env=env,
                             stdout=subprocess.DEVNULL, stderr=err)
    t0 = time.time()
    while not _workers(p.pid) and p.poll() is None and time.time() - t0 < 180:
        time.sleep(0.1)
    kids = _workers(p.pid)
    if not kids:
        p.kill()
        p.wait()
        pytest.fail(f"the worker never started (run exit {p.returncode}): {log.read_text()}")
    time.sleep(0.5)
    p.send_signal(sig)
    p.wait(timeout=30)
    t0 = time.time()
    while any(_alive(k) for k in kids) and time.time() - t0 < 10:
        time.sleep(0.1)
    assert not any(_alive(k) for k in kids)


@pytest.mark.gl
def test_result_files_are_readable_and_run_folders_movable(tmp_path):
    old = os.umask(0o022)
    try:
        p = run_cli("run", "cloud", *TINY, *IMP, "--no-gt", "--results", tmp_path,
                    "--name", "r")
    finally:
        os.umask(old)
    assert p.returncode == 0, p.stderr
    for f in ("summary.json", "report.html", "scene.toml", "gl-impostor/image.npy",
              "gl-impostor/run.json"):
        assert (tmp_path / "r" / f).stat().st_mode & 0o777 == 0o644, f
    moved = tmp_path / "elsewhere" / "moved"
    moved.parent.mkdir()
    (tmp_path / "r").rename(moved)
    assert not json.dumps(_summary(moved)).count(str(tmp_path))   # no absolute paths kept
    (moved / "report.html").unlink()
    assert run_cli("report", moved).returncode == 0 and (moved / "report.html").exists()
    p = run_cli("--json", "compare", moved, moved, cwd=tmp_path / "elsewhere")
    assert p.returncode == 0, p.stderr
    assert json.loads(p.stdout)["pairs"]["gl-impostor"]["metrics"]["ssim"] == 1.0


def test_the_wrapper_keeps_the_callers_folder(tmp_path):
    p = subprocess.run([str(ROOT / "dropbench"), "scene", "new", "cloud", "--particles", "20",
                        "--out", "my.toml"], cwd=tmp_path, capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    assert (tmp_path / "my.toml").exists() and (tmp_path / "my.npz").exists()
    assert not (ROOT / "my.toml").exists()


@pytest.mark.gl
def test_the_wheel_ships_every_shader_and_renders_installed(tmp_path):
    p = subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps",
                        "--no-build-isolation", "-q", "-w", str(tmp_path / "w"), str(ROOT)],
                       capture_output=True, text=True)
    assert p.returncode == 0, p.stderr[-2000:]
    wheel = next((tmp_path / "w").glob("dropbench-*.whl"))
    names = set(zipfile.ZipFile(wheel).namelist())
    shaders = [f.name for f in (ROOT / "shaders").iterdir()
               if f.is_file() and f.suffix != ".py"]
    assert shaders and all(f"shaders/{s}" in names for s in shaders), \
        sorted(set(f"shaders/{s}" for s in shaders) - names)
    # installed without the source tree: import it from the wheel's files alone
    site = tmp_path / "site"
    p = subprocess.run([sys.executable, "-m", "pip", "install", "--no-deps", "-q", "--target",
                        str(site), str(wheel)], capture_output=True, text=True)
    assert p.returncode == 0, p.stderr[-2000:]
    env = dict(os.environ, PYTHONPATH=str(site))
    run = tmp_path / "elsewhere"
    run.mkdir()
    p = subprocess.run([sys.executable, "-c", "import harness, shaders; print(harness.__file__,"
                        " shaders.__file__)"], env=env, cwd=run, capture_output=True, text=True)
    assert p.stdout.count(str(site)) == 2, p.stdout + p.stderr
    p = subprocess.run([sys.executable, "-m", "harness.cli", "render", "cloud", "--particles",
                        "30", "--resolution", "32x18", "--backend", "gl-tess", "--out", "o"],
                       env=env, cwd=run, capture_output=True, text=True)
    assert p.returncode == 0, p.stderr[-2000:]
    assert np.load(run / "o" / "image.npy").shape == (18, 32, 3)


@pytest.mark.gl
@pytest.mark.parametrize("fault,why", [("abort", "killed by signal SIGABRT"),
                                       ("exit", "exit status 9"),
                                       ("hang", "timed out after 10 s")])
def test_a_batch_job_that_kills_its_worker_fails_alone(fault, why, tmp_path, monkeypatch):
    """isolate.run_batch (a point's references share a worker): the job that crashes, exits
    or hangs the worker gets the failure it would get alone; the job after it still renders,
    in a worker of its own; each result is handed on as it finishes."""
    from harness.jobs import isolate
    ref = frozen(tmp_path / "scene", "cloud", 20, 0, (32, 18))
    jobs = [{**ref, "backend": b, "settings": {"warmup": 0, "frames": 1},
             "out": str(tmp_path / f"{i}-{b}")}
            for i, b in enumerate(["gl-impostor", "gl-tess", "gl-impostor"])]
    monkeypatch.setenv("DROPBENCH_FAULT", f"gl-tess:{fault}")
    seen = []
    rs = isolate.run_batch(jobs, 10 if fault == "hang" else 600, lambda i, r: seen.append(i))
    assert [r["status"] for r in rs] == ["ok", "failed", "ok"], rs
    assert rs[1]["reason"].startswith(why) and rs[1]["backend"] == "gl-tess", rs[1]
    assert seen == [0, 1, 2]
    assert all((tmp_path / f"{i}-gl-impostor" / "run.json").is_file() for i in (0, 2))
