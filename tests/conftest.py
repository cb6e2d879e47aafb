import subprocess
import sys

import pytest

# marker -> the backend whose probe decides whether tests with that marker can run here
NEEDS = {"gl": "gl-tess", "mitsuba": "mitsuba", "vtk": "vtk-sphere"}


# The files that take longest, longest first (measured: docs/measurements/test-time.md):
# `./dropbench test` hands whole files to its workers in this order, so they finish together
# instead of one waiting for a long file started last.
LONG_FIRST = ("test_accuracy.py", "test_bench_workflow.py", "test_converge.py",
              "test_driver.py", "test_results_integrity.py", "test_scene_fidelity.py",
              "test_sun_nee.py", "test_report_browser.py", "test_shading_lod.py",
              "test_interdroplet.py", "test_local_env.py", "test_bad_input.py",
              "test_mitsuba_alignment.py", "test_droplet_files.py")


@pytest.hookimpl(trylast=True)          # after -k/-m deselection: probe only what will run
def pytest_collection_modifyitems(config, items):
    """The gl / mitsuba / vtk markers gate: where the probe fails, those tests skip with its reason
    (and a test that needs GL without the marker fails loudly instead of skipping)."""
    from harness.jobs.probe import probe_backends
    rank = {name: i for i, name in enumerate(LONG_FIRST)}
    items.sort(key=lambda item: rank.get(item.path.name, len(rank)))     # stable
    needed = {m for item in items for m in NEEDS if m in item.keywords}
    probes = probe_backends([NEEDS[m] for m in sorted(needed)])          # concurrently
    for item in items:
        for mark in needed & set(item.keywords):
            ok, why = probes[NEEDS[mark]]
            if not ok:
                item.add_marker(pytest.mark.skip(reason=f"no {mark}: {why}"))


@pytest.fixture(autouse=True)
def private_gt_cache(tmp_path, monkeypatch):
    """Each test gets its own GT cache, so no test reads another's (or a user's) images."""
    monkeypatch.setenv("DROPBENCH_GT_CACHE", str(tmp_path / "gt-cache"))


def run_cli(*args, cwd=None):
    """Run the installed CLI as a user would; returns CompletedProcess."""
    return subprocess.run([sys.executable, "-m", "harness.cli", *map(str, args)],
                          capture_output=True, text=True, cwd=cwd)


def frozen(folder, arg="hard-cases:grazing-sun", particles=None, seed=None, resolution=None):
    """A job's scene reference: the scene frozen into folder, as a run does it."""
    from pathlib import Path
    from scenes import io
    scene = io.scene_from_arg(arg, particles, seed, resolution)
    return {"scene": str(io.freeze(scene, Path(folder)).resolve()), "scene_id": scene.id}
