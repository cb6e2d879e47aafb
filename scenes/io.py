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

from .errors import InputError
from .generators import GENERATORS, generate
from .model import (OCCLUDER_TYPES, Camera, Droplets, Environment, Material, Scene,
                    Sun)

_PARTS = {"camera": Camera, "sun": Sun, "environment": Environment, "material": Material}


def _build(cls, name, table):
    if not isinstance(table, dict):
        raise InputError(name, "expected a table")
    fields = {f.name for f in dataclasses.fields(cls)}
    for k in table:
        if k not in fields:
            raise InputError(f"{name}.{k}", f"unknown key; allowed: {', '.join(sorted(fields))}")
    return cls(**table)


def _occluder(i, table):
    if not isinstance(table, dict) or table.get("type") not in OCCLUDER_TYPES:
        raise InputError(f"occluders[{i}].type", f"must be one of {', '.join(OCCLUDER_TYPES)}")
    body = {k: v for k, v in table.items() if k != "type"}
    return _build(OCCLUDER_TYPES[table["type"]], f"occluders[{i}]", body)


def scene_from_dict(doc: dict, base_dir: Path = Path(".")) -> Scene:
    allowed = {"name", "droplets", "occluders", *_PARTS}
    for k in doc:
        if k not in allowed:
            raise InputError(k, f"unknown top-level key; allowed: {', '.join(sorted(allowed))}")
    dspec = doc.get("droplets")
    if not isinstance(dspec, dict):
        raise InputError("droplets", "missing table: give generator = NAME (with count, seed) "
                         "or file = 'droplets.npz'")
    base = None
    if "generator" in dspec:
        for k in dspec:
            if k not in ("generator", "count", "seed", "params"):
                raise InputError(f"droplets.{k}", "unknown key; allowed: generator, count, "
                                 "seed, params")
        cam = doc.get("camera", {})
        res = cam.get("resolution") if isinstance(cam, dict) else None
        base = generate(dspec["generator"], dspec.get("count"), dspec.get("seed", 0),
                        res, dspec.get("params"))
        droplets, source = base.droplets, base.source
    elif "file" in dspec:
        path = (base_dir / str(dspec["file"])).resolve()
        try:
            with np.load(path) as z:
                centers, radii = z["centers"], z["radii"]
        except FileNotFoundError:
            raise InputError("droplets.file", f"no such file: {path}") from None
        except (KeyError, ValueError, OSError) as e:
            raise InputError("droplets.file", f"{path} must be an .npz with arrays 'centers' "
                             f"and 'radii' ({e})") from None
        droplets = Droplets(centers, radii)
        source = dict(dspec.get("source", {}))
    else:
        raise InputError("droplets", "give generator = NAME or file = 'droplets.npz'")

    parts = {}
    for key, cls in _PARTS.items():
        if key in doc:
            parts[key] = _build(cls, key, doc[key])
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
    name = str(doc.get("name", base.name if base is not None else "scene"))
    return Scene(name, parts["camera"], droplets, sun=parts["sun"],
                 environment=parts["environment"], material=parts["material"],
                 occluders=occluders, source=source)


def load(path) -> Scene:
    path = Path(path)
    try:
        with open(path, "rb") as f:
            doc = tomllib.load(f)
    except FileNotFoundError:
        raise InputError("scene", f"no such file: {path}") from None
    except tomllib.TOMLDecodeError as e:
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


def _atomic_write(path: Path, write):
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
    try:
        write(tmp)
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()


def save(scene: Scene, toml_path) -> tuple[Path, Path]:
    """Write FILE.toml and FILE.npz beside it (atomically)."""
    toml_path = Path(toml_path)
    if toml_path.suffix != ".toml":
        raise InputError("--out", f"must end in .toml, got {toml_path}")
    toml_path.parent.mkdir(parents=True, exist_ok=True)
    npz_path = toml_path.with_suffix(".npz")

    def write_npz(tmp):
        with open(tmp, "wb") as f:
            np.savez(f, centers=scene.droplets.centers, radii=scene.droplets.radii)

    _atomic_write(npz_path, write_npz)
    text = tomli_w.dumps(to_dict(scene, npz_path.name))
    _atomic_write(toml_path, lambda tmp: tmp.write_text(text))
    return toml_path, npz_path


def parse_resolution(text):
    try:
        w, h = (int(x) for x in str(text).lower().split("x"))
    except ValueError:
        raise InputError("--resolution", f"expected WIDTHxHEIGHT like 640x360, got {text!r}") \
            from None
    return (w, h)


def scene_from_arg(arg: str, particles=None, seed=None, resolution=None) -> Scene:
    """A .toml path or a preset name ('tire-spray', 'hard-cases:close-corner', ...)."""
    if arg.endswith(".toml") or os.path.sep in arg:
        scene = load(arg)
        if particles is not None or seed is not None or resolution is not None:
            if not scene.source.get("generator"):
                raise InputError("--particles", "a scene with droplets from a file cannot be "
                                 "regenerated; drop --particles/--seed/--resolution")
            src = scene.source
            return generate(src["generator"], particles or src["count"],
                            src["seed"] if seed is None else seed,
                            resolution or scene.camera.resolution, src.get("params"))
        return scene
    name, _, case = arg.partition(":")
    params = {"case": case} if case else None
    if name not in GENERATORS:
        raise InputError("scene", f"unknown preset {arg!r}; choose one of "
                         f"{', '.join(GENERATORS)} or give a .toml scene file")
    return generate(name, particles, seed or 0, resolution, params)
