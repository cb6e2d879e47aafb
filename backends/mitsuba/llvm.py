"""Dr.Jit's LLVM backend needs libLLVM >= 16 (15 aborts with "Cannot select fminimum").
Find the newest one installed and point DRJIT_LIBLLVM_PATH at it before drjit is imported."""
from __future__ import annotations

import glob
import os
import re

SEARCH = ("/usr/lib/x86_64-linux-gnu", "/usr/lib/aarch64-linux-gnu", "/usr/lib64", "/usr/lib",
          "/usr/local/lib")
MIN_MAJOR = 16


def candidates() -> list[tuple[int, str]]:
    found = {}
    for d in SEARCH:
        for p in glob.glob(os.path.join(d, "libLLVM*.so*")):
            m = re.search(r"libLLVM(?:-|\.so\.)(\d+)", os.path.basename(p))
            if m and os.path.isfile(p):
                major = int(m.group(1))
                found.setdefault(os.path.realpath(p), (major, p))
    return sorted(found.values(), reverse=True)


def find_libllvm() -> str | None:
    for major, path in candidates():
        if major >= MIN_MAJOR:
            return path
    return None


def ensure_drjit_llvm() -> str | None:
    """Set DRJIT_LIBLLVM_PATH unless the user already did; returns the path in use."""
    if os.environ.get("DRJIT_LIBLLVM_PATH"):
        return os.environ["DRJIT_LIBLLVM_PATH"]
    path = find_libllvm()
    if path:
        os.environ["DRJIT_LIBLLVM_PATH"] = path
    return path
