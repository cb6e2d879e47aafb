"""Atomic file writes (temp file in the same folder + fsync + rename), so an interrupted
command never leaves a half-written file where a finished one was. Scene files and results
both write through here."""
from __future__ import annotations

import os
import tempfile
from pathlib import Path


def _umask() -> int:
    old = os.umask(0o022)
    os.umask(old)
    return old


FILE_MODE = 0o666 & ~_umask()     # what open() would give; mkstemp's 0600 hid results from others


def write(path, fill, mode="wb"):
    """fill(f) writes the content into the open temp file f; then it replaces path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    try:
        os.fchmod(fd, FILE_MODE)
        with os.fdopen(fd, mode) as f:
            fill(f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
