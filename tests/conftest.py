import functools
import subprocess
import sys

import pytest

# marker -> the backend whose probe decides whether tests with that marker can run here
NEEDS = {"gl": "gl-tess", "mitsuba": "mitsuba", "vtk": "vtk-sphere"}


@functools.lru_cache(maxsize=None)
def _probes() -> dict:
    from harness.jobs.probe import probe_backends
    return probe_backends(sorted(set(NEEDS.values())))


def pytest_collection_modifyitems(config, items):
    """The gl / mitsuba / vtk markers gate: where the probe fails, those tests skip with its reason
    (and a test that needs GL without the marker fails loudly instead of skipping)."""
    if not any(m in item.keywords for item in items for m in NEEDS):
        return
    probes = _probes()
    for item in items:
        for mark, backend in NEEDS.items():
            ok, why = probes[backend]
            if mark in item.keywords and not ok:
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
