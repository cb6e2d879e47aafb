import subprocess
import sys

import pytest

# marker -> the backend whose probe decides whether tests with that marker can run here
NEEDS = {"gl": "gl-tess", "mitsuba": "mitsuba", "vtk": "vtk-sphere"}
# for tests of plumbing, not of the sun's light: a GT's orders table of 2^16 rays (0.5 s)
# instead of 2^21 (19 s on 2 cores), each new material or sun being a new table
SMALL_SUN_TABLE = ("--gt-set", "sun_rays=65536")


# The files that take longest (40-275 worker-seconds each on 2 cores here; the others under
# 30 s), longest first: ./dropbench test hands files to its workers in collection order
# (--no-loadscope-reorder); by test count, the long ones that came last kept one worker busy
# for 60-80 s while the other idled.
LONGEST_FIRST = ("test_sun_nee.py", "test_results_integrity.py", "test_accuracy.py",
                 "test_converge.py", "test_driver.py", "test_report_browser.py",
                 "test_bench_workflow.py", "test_shading_lod.py", "test_scene_fidelity.py",
                 "test_interdroplet.py", "test_mitsuba_alignment.py", "test_local_env.py")


@pytest.hookimpl(trylast=True)          # after -k/-m deselection: probe only what will run
def pytest_collection_modifyitems(config, items):
    """The gl / mitsuba / vtk markers gate: where the probe fails, those tests skip with its reason
    (and a test that needs GL without the marker fails loudly instead of skipping). Files in
    LONGEST_FIRST order come first, the others after in their own order."""
    rank = {name: i for i, name in enumerate(LONGEST_FIRST)}
    items.sort(key=lambda item: rank.get(item.path.name, len(rank)))      # stable
    from harness.jobs.probe import probe_backends
    needed = {m for item in items for m in NEEDS if m in item.keywords}
    probes = probe_backends([NEEDS[m] for m in sorted(needed)])          # concurrently
    for item in items:
        for mark in needed & set(item.keywords):
            ok, why = probes[NEEDS[mark]]
            if not ok:
                item.add_marker(pytest.mark.skip(reason=f"no {mark}: {why}"))


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_protocol(item, nextitem):
    """Under xdist, a test marked `serial` (it times something against a baseline of the same
    machine) runs while no other test does, its fixtures' set-up included: a readers-writer
    lock over the workers, with a turnstile so a waiting serial test is not starved."""
    if not hasattr(item.config, "workerinput"):
        yield
        return
    import fcntl
    # the run's temporary folder (each worker's basetemp is inside it; pytest prunes old ones)
    run = item.config._tmp_path_factory.getbasetemp().parent
    serial = item.get_closest_marker("serial") is not None
    with open(run / "serial-turnstile.lock", "a") as turn, open(run / "serial-room.lock", "a") as room:
        fcntl.flock(turn, fcntl.LOCK_EX if serial else fcntl.LOCK_SH)
        if not serial:
            fcntl.flock(turn, fcntl.LOCK_UN)         # only waits while a serial test waits
        fcntl.flock(room, fcntl.LOCK_EX if serial else fcntl.LOCK_SH)
        try:
            yield
        finally:
            fcntl.flock(room, fcntl.LOCK_UN)
            fcntl.flock(turn, fcntl.LOCK_UN)


@pytest.fixture(autouse=True)
def private_gt_cache(tmp_path, monkeypatch):
    """Each test gets its own GT cache, so no test reads another's (or a user's) images."""
    monkeypatch.setenv("DROPBENCH_GT_CACHE", str(tmp_path / "gt-cache"))


def run_cli(*args, cwd=None):
    """Run the installed CLI as a user would; returns CompletedProcess."""
    return subprocess.run([sys.executable, "-m", "harness.cli", *map(str, args)],
                          capture_output=True, text=True, cwd=cwd)


def run_cli_here(*args):
    """The CLI's main() in this process (its parser and commands, no new interpreter: 0.4 s
    less a call), for the many calls that stop before any work or render in process anyway;
    returns CompletedProcess. An exception main() does not handle propagates (a traceback)."""
    import contextlib
    import io
    import signal
    from harness import cli
    out, err = io.StringIO(), io.StringIO()
    sigterm = signal.getsignal(signal.SIGTERM)          # main() installs its own
    code = 0
    try:
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            cli.main([str(a) for a in args])
    except SystemExit as e:
        code = e.code if isinstance(e.code, int) else int(e.code is not None)
    finally:
        signal.signal(signal.SIGTERM, sigterm)
    return subprocess.CompletedProcess(args, code, out.getvalue(), err.getvalue())


def mitsuba():
    """The mitsuba module with the variant a GT would render in ('auto') set."""
    from backends.mitsuba import variants
    mi = variants.load()
    mi.set_variant(variants.select_variant("auto"))
    return mi


def frozen(folder, arg="hard-cases:grazing-sun", particles=None, seed=None, resolution=None):
    """A job's scene reference: the scene frozen into folder, as a run does it."""
    from pathlib import Path
    from scenes import io
    scene = io.scene_from_arg(arg, particles, seed, resolution)
    return {"scene": str(io.freeze(scene, Path(folder)).resolve()), "scene_id": scene.id}
