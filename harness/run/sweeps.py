"""Sweeps: --grid specs in; the grid's points, their folder names and the sweep's name out."""
from __future__ import annotations

import hashlib
import itertools
import json

from scenes import InputError
from scenes.model import MAX_DROPLETS, check_int
from harness.gt.converge import ABLATION_MAX_SPP
from harness.run import folders

SCENE_KEYS = ("particles", "seed", "resolution")     # grid keys that change the scene itself


def _value(key, text):
    text = text.strip()
    if key == "resolution":
        from scenes.io import parse_resolution
        return list(parse_resolution(text, f"--grid {key}"))
    try:
        x = float(text)
        v = int(x) if x == int(x) and ("e" in text.lower() or "." not in text) else x
    except (ValueError, OverflowError):
        v = text
    if key == "particles":
        return check_int(f"--grid {key}", v, 1, MAX_DROPLETS)
    if key == "seed":
        return check_int(f"--grid {key}", v, 0, 2**63 - 1)
    return v


def parse_grid(specs) -> dict:
    grid = {}
    for spec in specs or []:
        key, sep, vals = spec.partition("=")
        key = key.strip()
        if not sep or not key or not vals.strip():
            raise InputError("--grid", f"expected key=v1,v2,...; got {spec!r}")
        if key in grid:
            raise InputError("--grid", f"{key!r} given twice")
        grid[key] = [_value(key, v) for v in vals.split(",") if v.strip()]
        if not grid[key]:
            raise InputError(f"--grid {key}", "give at least one value")
    return grid


def point_id(values: dict) -> str:
    """The point's folder name: key=value pairs in key order, each part made path-safe."""
    parts = []
    for k, v in sorted(values.items()):
        v = "x".join(map(str, v)) if isinstance(v, list) else str(v)
        parts.append(f"{k.replace('.', '-')}={v}")
    return folders.slug("_".join(parts) or "default", 200)


def sweep_points(grid: dict):
    keys = list(grid)
    for combo in itertools.product(*(grid[k] for k in keys)):
        yield dict(zip(keys, combo))


def ablation_key(ablation: int, gt) -> dict:
    """How the error split's references (their spp cap, 0 = none) enter a config id or a
    sweep's name: the cap only where it is not the default, so earlier names stay."""
    return {"ablation": bool(ablation and gt),
            **({"ablation_max_spp": ablation} if ablation not in (0, ABLATION_MAX_SPP) else {})}


def sweep_name(scene, grid: dict, backends, sets: dict, gt, ablation: int) -> str:
    """From the base scene's id (so --particles/--seed/--resolution count), the grid (key
    order does not), the backends, their settings and the GT request."""
    key = ablation_key(ablation, gt)
    blob = json.dumps([scene.id, sorted(grid.items()), sorted(backends), sorted(sets.items()),
                       gt, key.pop("ablation"), *key.values()], default=str)
    return f"sweep-{folders.slug(scene.name)}-{hashlib.sha1(blob.encode()).hexdigest()[:8]}"
