"""GLSL sources. `source(name, defines)` expands `#include "file.glsl"` (each file once) and
puts `#version` and the defines first, so every GL backend composes the same library files."""
from __future__ import annotations

import re
from pathlib import Path

DIR = Path(__file__).parent
_INCLUDE = re.compile(r'^\s*#include\s+"([^"]+)"\s*$', re.M)


def _expand(name: str, seen: set) -> str:
    if name in seen:
        return ""
    seen.add(name)
    text = (DIR / name).read_text()
    return _INCLUDE.sub(lambda m: _expand(m.group(1), seen), text)


def source(name: str, defines: dict | None = None) -> str:
    head = ["#version 450 core"]
    for k, v in sorted((defines or {}).items()):
        if v is False or v is None:
            continue
        head.append(f"#define {k}" + ("" if v is True else f" {v}"))
    return "\n".join(head) + "\n#line 1\n" + _expand(name, set())
