"""GLSL sources. `source(name, defines)` expands `#include "file.glsl"` (each file once) and
puts `#version` and the defines first, so every GL backend composes the same library files.
Line numbers say the file: line L of the n-th shader file is numbered (n+1)*STRIDE + L
(`#line`), so a compile log names the file and line it came from once `explain(log)`
rewrites it. (The source-string number of `#line L N` would be the standard way, but Mesa
22.3 drops it from semantic errors.)"""
from __future__ import annotations

import functools
import re
from pathlib import Path

DIR = Path(__file__).parent
_INCLUDE = re.compile(r'^\s*#include\s+"([^"]+)"\s*$', re.M)
_OPEN, _CLOSE = re.compile(r"^\s*#\s*if"), re.compile(r"^\s*#\s*endif")
STRIDE = 10000
# Mesa writes "S:L(C): error", NVIDIA "S(L) : error"
_LOCATION = re.compile(r"^(\d+)(?::(\d+)\(\d+\)|\((\d+)\))", re.M)


def _paths() -> list[Path]:
    return sorted((p for p in DIR.iterdir() if p.suffix in
                   {".glsl", ".vert", ".frag", ".geom", ".tesc", ".tese", ".comp"}),
                  key=lambda p: p.name)


def files() -> list[str]:
    """Every shader file, in source-number order."""
    return [p.name for p in _paths()]


def _expand(name: str, seen: set) -> str:
    if name in seen:
        return ""
    seen.add(name)
    base = (files().index(name) + 1) * STRIDE
    lines = (DIR / name).read_text().split("\n")
    if len(lines) >= STRIDE:
        raise ValueError(f"{name}: {len(lines)} lines; shaders.STRIDE allows {STRIDE - 1}")
    out, depth = [f"#line {base + 1}"], 0
    for i, line in enumerate(lines):
        depth += bool(_OPEN.match(line)) - bool(_CLOSE.match(line))
        m = _INCLUDE.match(line)
        if m and depth:
            # included once: its text would vanish with the branch, for every later includer
            raise ValueError(f"{name}:{i + 1}: #include inside #if; include unconditionally")
        if m:
            out += [_expand(m.group(1), seen), f"#line {base + i + 2}"]
        else:
            out.append(line)
    return "\n".join(out)


def source(name: str, defines: dict | None = None) -> str:
    head = ["#version 450 core"]
    for k, v in sorted((defines or {}).items()):
        if v is False or v is None:
            continue
        head.append(f"#define {k}" + ("" if v is True else f" {v}"))
    stamp = tuple((p.name, st.st_mtime_ns, st.st_size) for p in _paths() for st in [p.stat()])
    return "\n".join(head) + "\n" + _expanded(DIR, name, stamp)


@functools.lru_cache(maxsize=256)
def _expanded(folder: Path, name: str, stamp: tuple) -> str:
    # keyed by every file's name, mtime and size: an edited, added or removed file expands
    # again (a GL prepare expands its sources 20-odd times; reading and matching them each
    # time was 0.2 s of a 0.6 s prepare)
    return _expand(name, set())


def explain(log: str) -> str:
    """A compile log with each 'N:L' source location written as 'file:L'."""
    names = files()

    def where(m):
        n, line = divmod(int(m.group(2) or m.group(3)), STRIDE)
        return f"{names[n - 1]}:{line}" if 0 < n <= len(names) else m.group(0)
    return _LOCATION.sub(where, log)
