"""Where results go: folder names that stay inside --results whatever the user typed, a fresh
folder per run (two runs started in the same second get two), and a check that the results
folder can be written before any work starts."""
from __future__ import annotations

import errno
import os
import re
import tempfile
from datetime import datetime, timezone
from pathlib import Path

from scenes import InputError

_UNSAFE = re.compile(r"[^A-Za-z0-9._=,+-]+|\.{2,}")


def slug(text: str, limit: int = 100) -> str:
    """Any text as one safe path component: no separators, no '..', no leading dot, bounded
    length."""
    s = re.sub("_{2,}", "_", _UNSAFE.sub("_", str(text))).lstrip(".") or "_"
    return s[:limit]


def check_name(name: str, field: str = "--name") -> str:
    """A user-given folder name: one plain component under --results, or an error."""
    if (not name or name in (".", "..") or name.startswith(".") or "/" in name
            or "\\" in name or "\0" in name or len(name) > 200):
        raise InputError(field, f"must be a plain folder name under --results (no '/', not "
                         f"starting with '.'), got {name!r}")
    return name


def writable(results: Path, field: str = "--results") -> Path:
    """Create --results if needed and prove a file can be written there."""
    results = Path(results)
    try:
        results.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=".write-test.", dir=results)
        os.close(fd)
        os.unlink(tmp)
    except OSError as e:
        raise InputError(field, f"cannot write to {results}: {e.strerror or e}; give a "
                         "writable folder") from None
    return results


def fresh(results: Path, base: str) -> Path:
    """A new folder results/base-<UTC time>[-k], created here (exclusive), so concurrent
    runs never share one."""
    stamp = datetime.now(timezone.utc).strftime("%Y%m%d-%H%M%S")
    stem = f"{slug(base)}-{stamp}"
    for k in range(1, 10_000):
        d = Path(results) / (stem if k == 1 else f"{stem}-{k}")
        try:
            d.mkdir(parents=True)
            return d
        except FileExistsError:
            continue
        except OSError as e:
            if e.errno == errno.EEXIST:
                continue
            raise InputError("--results", f"cannot create {d}: {e.strerror}") from None
    raise InputError("--results", f"no free folder name for {stem} in {results}")
