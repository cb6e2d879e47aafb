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


def made_once(path, load, make, save):
    """load(path), or make() it and save(path, value) it: a file that costs seconds to make
    and that processes started together all need (a GT's shard workers, the test workers).
    One makes it while the others wait on a lock beside it, then load what it wrote. A folder
    that cannot be written: made here, again next time."""
    import fcntl
    path = Path(path)
    try:
        return load(path)
    except (OSError, KeyError, ValueError):
        pass
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        lock = open(path.with_name(path.name + ".lock"), "w")
    except OSError:
        return make()
    with lock:
        fcntl.flock(lock, fcntl.LOCK_EX)             # released when the file closes
        try:
            return load(path)                        # made while this one waited
        except (OSError, KeyError, ValueError):
            pass
        value = make()
        try:
            save(path, value)
        except OSError:
            pass                                     # a full disk: made again next time
        return value
