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


def run_cli(*args, cwd=None):
    """Run the installed CLI as a user would; returns CompletedProcess."""
    return subprocess.run([sys.executable, "-m", "harness.cli", *map(str, args)],
                          capture_output=True, text=True, cwd=cwd)
