import functools
import subprocess
import sys

import pytest


@functools.lru_cache(maxsize=None)
def gl_available():
    from backends.gl_tess import GLTessBackend
    return GLTessBackend.available()


@pytest.fixture
def need_gl():
    ok, why = gl_available()
    if not ok:
        pytest.skip(f"no GL: {why}")


@functools.lru_cache(maxsize=None)
def mitsuba_available():
    from backends.mitsuba_gt import MitsubaBackend
    return MitsubaBackend.available()


@pytest.fixture
def need_mitsuba():
    ok, why = mitsuba_available()
    if not ok:
        pytest.skip(f"no Mitsuba: {why}")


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
