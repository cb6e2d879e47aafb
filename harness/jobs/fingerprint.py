"""Machine fingerprint recorded with every result: CPU, memory, Python, package versions.
The renderer/device string comes from each Frame."""
from __future__ import annotations

import functools
import os
import platform
import subprocess
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path

from backends.base import cpu_model

PACKAGES = ("numpy", "moderngl", "glcontext", "mitsuba", "drjit", "scikit-image", "scipy",
            "pillow", "OpenEXR", "flip-evaluator", "matplotlib", "dask", "distributed", "vtk",
            "h5py", "Jinja2")


def memory_gib() -> float:
    try:
        return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES") / 2**30
    except (ValueError, OSError, AttributeError):
        return float("nan")


def packages() -> dict:
    out = {}
    for p in PACKAGES:
        try:
            out[p] = version(p)
        except PackageNotFoundError:
            out[p] = None
    return out


@functools.lru_cache(maxsize=None)
def source() -> dict:
    """The git commit of the code that ran and whether tracked files differed from it; None
    where the code is not a git checkout's (an installed wheel)."""
    root = Path(__file__).resolve().parents[2]
    if not (root / ".git").exists():
        return {"commit": None, "dirty": None}
    try:
        head = subprocess.run(["git", "-C", str(root), "rev-parse", "HEAD"],
                              capture_output=True, text=True, timeout=10)
        diff = subprocess.run(["git", "-C", str(root), "status", "--porcelain",
                               "--untracked-files=no"], capture_output=True, text=True,
                              timeout=10)
    except (OSError, subprocess.TimeoutExpired):
        return {"commit": None, "dirty": None}
    if head.returncode or diff.returncode:
        return {"commit": None, "dirty": None}
    return {"commit": head.stdout.strip(), "dirty": bool(diff.stdout.strip())}


def machine() -> dict:
    return {"cpu": cpu_model(), "cores": os.cpu_count(), "memory_gib": round(memory_gib(), 1),
            "python": platform.python_version(), "platform": platform.platform(),
            "packages": packages()}
