"""Scene files: TOML (tomllib) for everything but the arrays, which live in an .npz with
`centers` and `radii`, or come from a generator spec. Loading what `save` wrote round-trips
bit-exactly (floats are written with repr, arrays are stored raw).

Anywhere a scene is taken, a preset name works too (`scene_from_arg`)."""
from __future__ import annotations

import dataclasses
import os
import tomllib
from pathlib import Path

import numpy as np
import tomli_w

from . import atomic, droplet_files
from .errors import InputError
from .generators import generate
from .model import (OCCLUDER_TYPES, Camera, Environment, Material, Scene,
                    Sun, _short, check_resolution)

_PARTS = {"camera": Camera, "sun": Sun, "environment": Environment, "material": Material}


def _build(cls, name, table, base=None):
    """cls from a TOML table; keys it does not give come from `base` (a generator's part)
    or the class defaults. Unknown and missing keys are named."""
    if not isinstance(table, dict):
        raise InputError(name, f"expected a table, got {_short(table)}")
    fields = {f.name: f for f in dataclasses.fields(cls)}
    for k in table:
        if k not in fields:
            raise InputError(f"{name}.{k}", f"unknown key; allowed: {', '.join(sorted(fields))}")
    if base is not None:
        table = {**{k: getattr(base, k) for k in fields}, **table}
    missing = [k for k, f in fields.items() if k not in table
               and f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING]
    if missing:
        raise InputError(f"{name}.{missing[0]}", f"missing key (required: {', '.join(missing)})")
    return cls(**table)


def _occluder(i, table):
    kinds = ", ".join(OCCLUDER_TYPES)
    if not isinstance(table, dict):
        raise InputError(f"occluders[{i}]", f"expected a table with type = {kinds}")
    kind = table.get("type")
    if not isinstance(kind, str) or kind not in OCCLUDER_TYPES:
        raise InputError(f"occluders[{i}].type", f"must be one of {kinds}; got {_short(kind)}")
    body = {k: v for k, v in table.items() if k != "type"}
    try:
        return _build(OCCLUDER_TYPES[kind], f"occluders[{i}]", body)
    except InputError as e:           # 'cylinder.radius', 'texture.cells[0]': say which one
        rest = e.field.split(".", 1)[1] if e.field.startswith(kind + ".") else e.field
        if rest.startswith(f"occluders[{i}]"):
            raise
        raise InputError(f"occluders[{i}].{rest}", e.message) from None


def _keys(name, table, allowed):
    for k in table:
        if k not in allowed:
            raise InputError(f"{name}.{k}", f"unknown key; allowed: {', '.join(allowed)}")


def scene_from_dict(doc: dict, base_dir: Path = Path(".")) -> Scene:
    allowed = {"name", "droplets", "occluders", *_PARTS}
    for k in doc:
        if k not in allowed:
            raise InputError(k, f"unknown top-level key; allowed: {', '.join(sorted(allowed))}")
    dspec = doc.get("droplets")
    if not isinstance(dspec, dict):
        raise InputError("droplets", "missing table: give generator = NAME (with count, seed) "
                         "or file = 'droplets.npz' (or .csv, .vtp, .vtu, .vtk, .h5, .vti, .vtr)")
    base = None
    if "generator" in dspec:
        _keys("droplets", dspec, ("generator", "count", "seed", "params"))
        cam = doc.get("camera", {})
        res = cam.get("resolution") if isinstance(cam, dict) else None
        if res is not None:
            res = check_resolution("camera.resolution", res)
        params = dspec.get("params", {})
        if not isinstance(params, dict):
            raise InputError("droplets.params", f"expected a table, got {_short(params)}")
        base = generate(dspec["generator"], dspec.get("count"), dspec.get("seed", 0), res,
                        params, field="droplets")
        droplets, source = base.droplets, base.source
    elif "file" in dspec:
        _keys("droplets", dspec, ("file", "source", *droplet_files.KEYS))
        if not isinstance(dspec["file"], str):
            raise InputError("droplets.file", f"expected a path string, got "
                             f"{_short(dspec['file'])}")
        droplets = droplet_files.read((base_dir / dspec["file"]).resolve(), dspec)
        source = dspec.get("source", {})
        if not isinstance(source, dict):
            raise InputError("droplets.source", f"expected a table, got {_short(source)}")
    else:
        raise InputError("droplets", "give generator = NAME or file = 'droplets.npz'")

    parts = {}
    for key, cls in _PARTS.items():
        if key in doc:
            parts[key] = _build(cls, key, doc[key], getattr(base, key, None))
        elif base is not None:
            parts[key] = getattr(base, key)
        elif key == "camera":
            raise InputError("camera", "missing table (position, target, fov_y_deg, resolution)")
        else:
            parts[key] = cls()
    if "occluders" in doc:
        occ = doc["occluders"]
        if not isinstance(occ, list):
            raise InputError("occluders", "expected an array of tables [[occluders]]")
        occluders = tuple(_occluder(i, t) for i, t in enumerate(occ))
    else:
        occluders = base.occluders if base is not None else ()
    name = doc.get("name", base.name if base is not None else "scene")
    if not isinstance(name, str) or not name.strip() or len(name) > 200:
        raise InputError("name", f"expected a non-empty string of at most 200 characters, got "
                         f"{_short(name)}")
    return Scene(name, parts["camera"], droplets, sun=parts["sun"],
                 environment=parts["environment"], material=parts["material"],
                 occluders=occluders, source=dict(source))


def load(path) -> Scene:
    path = Path(path)
    try:
        with open(path, "rb") as f:
            doc = tomllib.load(f)
    except FileNotFoundError:
        raise InputError("scene", f"no such file: {path}") from None
    except IsADirectoryError:
        raise InputError("scene", f"{path} is a folder; give a .toml scene file") from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as e:
        raise InputError("scene", f"{path} is not valid TOML: {e}") from None
    return scene_from_dict(doc, path.parent)


def _plain(obj):
    if dataclasses.is_dataclass(obj):
        return {f.name: _plain(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, (tuple, list)):
        return [_plain(x) for x in obj]
    if isinstance(obj, (np.floating, np.integer)):
        return obj.item()
    return obj


def to_dict(scene: Scene, npz_name: str) -> dict:
    doc = {"name": scene.name}
    for key in _PARTS:
        doc[key] = _plain(getattr(scene, key))
    doc["occluders"] = [{"type": o.kind, **_plain(o)} for o in scene.occluders]
    doc["droplets"] = {"file": npz_name}
    if scene.source:
        doc["droplets"]["source"] = scene.source
    return doc


def save(scene: Scene, toml_path, npz_name: str | None = None) -> tuple[Path, Path]:
    """Write FILE.toml and its droplets (FILE.npz, or npz_name) beside it, atomically."""
    toml_path = Path(toml_path)
    if toml_path.suffix != ".toml":
        raise InputError("--out", f"must end in .toml, got {toml_path}")
    try:
        toml_path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise InputError("--out", f"cannot create {toml_path.parent}: {e.strerror}") from None
    npz_path = toml_path.with_name(npz_name) if npz_name else toml_path.with_suffix(".npz")

    atomic.write(npz_path, lambda f: np.savez(f, centers=scene.droplets.centers,
                                               radii=scene.droplets.radii))
    text = tomli_w.dumps(to_dict(scene, npz_path.name))
    atomic.write(toml_path, lambda f: f.write(text), "w")
    return toml_path, npz_path


# --- the frozen scene of a run ---------------------------------------------------------------
# A run (and each sweep point) writes its scene once into its folder; every worker, shard,
# cache key and report reads that copy, never a spec to re-derive (a re-derived scene is how an
# edited scene file got replaced by its regenerated source).

FROZEN = "scene.toml"
FROZEN_DROPLETS = "droplets.npz"


def freeze(scene: Scene, folder) -> Path:
    """Write scene.toml + droplets.npz into folder (atomically); returns the .toml path.
    A folder that already holds this scene is left as it is."""
    toml = Path(folder) / FROZEN
    if toml.exists():
        try:
            if load(toml).id == scene.id:
                return toml
        except InputError:
            pass                    # damaged: write it again
    save(scene, toml, FROZEN_DROPLETS)
    if load(toml).id != scene.id:          # the round trip is bit-exact by design: check it
        raise RuntimeError(f"frozen scene {toml} does not reload as {scene.id}")
    return toml


def load_frozen(path, scene_id: str | None = None) -> Scene:
    """A frozen scene, checked against the id the run recorded for it."""
    scene = load(path)
    if scene_id is not None and scene.id != scene_id:
        raise InputError("scene", f"{path} holds scene {scene.id}, but the run recorded "
                         f"{scene_id}: the run folder was modified; re-run it")
    return scene


def parse_resolution(text, field="--resolution"):
    try:
        w, h = (int(x) for x in str(text).lower().split("x"))
    except ValueError:
        raise InputError(field, f"expected WIDTHxHEIGHT like 640x360, got {text!r}") from None
    return check_resolution(field, (w, h))


def scene_from_arg(arg: str, particles=None, seed=None, resolution=None) -> Scene:
    """A .toml path or a preset name ('tire-spray', 'hard-cases:close-corner', ...).

    For a scene file, --resolution replaces its camera's resolution and --particles/--seed
    regenerate only its droplets (from its [droplets] source generator); every other field
    stays as the file says."""
    if arg.endswith(".toml") or os.path.sep in arg:
        scene = load(arg)
        if particles is not None or seed is not None:
            src = scene.source
            if not src.get("generator"):
                flag = "--particles" if particles is not None else "--seed"
                raise InputError(flag, f"{arg} takes its droplets from a file, not from a "
                                 "generator: drop --particles/--seed (--resolution works)")
            gen = generate(src["generator"], src["count"] if particles is None else particles,
                           src.get("seed", 0) if seed is None else seed,
                           resolution or scene.camera.resolution, src.get("params"))
            scene = dataclasses.replace(scene, droplets=gen.droplets, source=gen.source)
        if resolution is not None:
            cam = dataclasses.replace(scene.camera, resolution=tuple(resolution))
            scene = dataclasses.replace(scene, camera=cam)
        return scene
    name, _, case = arg.partition(":")
    params = {"case": case} if case else None
    return generate(name, particles, 0 if seed is None else seed, resolution, params)
