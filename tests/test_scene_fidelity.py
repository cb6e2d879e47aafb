"""The scene a user writes is the scene rendered: every field of a scene file, edited, changes
the render through `render`, `run`, `sweep` and `gt`; runs record and render one frozen copy."""
import json
import tomllib

import numpy as np
import pytest
import tomli_w

from scenes import Box, Camera, Cylinder, Droplets, Plane, Scene, Sun, io
from scenes.model import Checker
from tests.conftest import SMALL_SUN_TABLE, run_cli, run_cli_here

FAST = ["--set", "warmup=0", "--set", "frames=1"]


def base_scene() -> Scene:
    """A few large droplets in front of a plane, a box and a cylinder: every occluder kind
    and the sky in view, droplets from a file with no generator behind them."""
    rng = np.random.default_rng(5)
    centers = np.stack([rng.uniform(-0.5, 0.5, 12), rng.uniform(0.4, 1.0, 12),
                        rng.uniform(0.8, 1.4, 12)], 1)
    radii = rng.uniform(0.04, 0.09, 12)
    occ = (Plane(center=(0, 0, 0), normal=(0, 1, 0), size=(8, 8),
                 texture=Checker(a=(0.5, 0.5, 0.45), b=(0.2, 0.2, 0.2), cells=(8, 8))),
           Box(center=(-0.6, 0.5, -0.5), size=(0.6, 1.0, 0.6),
               texture=Checker(a=(0.6, 0.1, 0.1), b=(0.3, 0.05, 0.05), cells=(4, 4))),
           Cylinder(center=(0.6, 0.4, -0.4), axis=(0, 1, 0), radius=0.3, length=0.8,
                    texture=Checker(a=(0.1, 0.4, 0.1), b=(0.05, 0.2, 0.05), cells=(12, 2))))
    cam = Camera(position=(0, 1.0, 3.0), target=(0, 0.6, 0), fov_y_deg=45,
                 resolution=(96, 54), near=0.05, far=50)
    return Scene("fields", cam, Droplets(centers, radii), sun=Sun(direction=(0.3, -0.8, -0.5)),
                 occluders=occ)


def _set(path, value):
    """An edit of the TOML document: path like 'material.ior' or 'occluders.1.size'."""
    def edit(doc):
        *keys, last = path.split(".")
        t = doc
        for k in keys:
            t = t[int(k)] if k.isdigit() else t[k]
        t[int(last) if last.isdigit() else last] = value
    return edit


def _other_droplets(doc, folder):
    d = base_scene().droplets
    np.savez(folder / "other.npz", centers=d.centers[:6] + np.float32(0.05), radii=d.radii[:6])
    doc["droplets"]["file"] = "other.npz"


# Every field of a scene file and an edit a user might make; GL backends show them all but
# the path tracer's sun-disk radius, checked with mitsuba below.
EDITS = {
    "camera.position": _set("camera.position", [0.3, 1.1, 2.8]),
    "camera.target": _set("camera.target", [0.1, 0.5, 0.0]),
    "camera.up": _set("camera.up", [0.2, 1.0, 0.0]),
    "camera.fov_y_deg": _set("camera.fov_y_deg", 20.0),
    "camera.resolution": _set("camera.resolution", [80, 60]),
    "camera.near": _set("camera.near", 1.8),
    "camera.far": _set("camera.far", 3.0),
    "sun.direction": _set("sun.direction", [-0.5, -0.5, -0.7]),
    "sun.irradiance": _set("sun.irradiance", [9.0, 1.0, 1.0]),
    "environment.type": _set("environment.type", "none"),
    "environment.zenith": _set("environment.zenith", [0.9, 0.2, 0.1]),
    "environment.horizon": _set("environment.horizon", [0.1, 0.9, 0.1]),
    "environment.ground": _set("environment.ground", [0.9, 0.9, 0.0]),
    "environment.intensity": _set("environment.intensity", 2.0),
    "material.ior": _set("material.ior", 2.5),
    "material.absorption": _set("material.absorption", [200.0, 1.0, 1.0]),
    "material.roughness": _set("material.roughness", 0.3),
    "material.diffuse_weight": _set("material.diffuse_weight", 0.8),
    "plane.center": _set("occluders.0.center", [0, -0.3, 0]),
    "plane.normal": _set("occluders.0.normal", [0.3, 1, 0]),
    "plane.size": _set("occluders.0.size", [1.0, 1.0]),
    "plane.texture": _set("occluders.0.texture", {"a": [1, 1, 0], "b": [0, 0, 1],
                                                  "cells": [3, 3]}),
    "box.center": _set("occluders.1.center", [-0.2, 0.5, -0.5]),
    "box.size": _set("occluders.1.size", [0.2, 1.5, 0.6]),
    "box.texture": _set("occluders.1.texture.cells", [1, 9]),
    "cylinder.center": _set("occluders.2.center", [0.9, 0.4, -0.4]),
    "cylinder.axis": _set("occluders.2.axis", [1, 0, 0]),
    "cylinder.radius": _set("occluders.2.radius", 0.5),
    "cylinder.length": _set("occluders.2.length", 0.2),
    "cylinder.segments": _set("occluders.2.segments", 8),
    "cylinder.texture": _set("occluders.2.texture.a", [1.0, 1.0, 1.0]),
    "name": _set("name", "renamed"),
}


@pytest.fixture(scope="module")
def base_file(tmp_path_factory):
    d = tmp_path_factory.mktemp("scene")
    toml, _ = io.save(base_scene(), d / "base.toml")
    return toml


def _edited(base_toml, folder, edit):
    doc = tomllib.loads(base_toml.read_text())
    doc["droplets"]["file"] = str(base_toml.with_suffix(".npz"))
    if edit is _other_droplets:
        edit(doc, folder)
    else:
        edit(doc)
    f = folder / "edited.toml"
    f.write_text(tomli_w.dumps(doc))
    return f


def _render(scene_file, out, backend="gl-impostor", *extra, run=run_cli):
    """run=run_cli_here: `dropbench render` in this process, its parser and command without a
    new interpreter (and backend probe) for each of the 37 fields (1 s each); the other tests
    here, and the base render the fields are compared with, run the installed CLI."""
    p = run("render", scene_file, "--backend", backend, "--out", out, *FAST, *extra)
    assert p.returncode == 0, p.stderr
    return np.load(out / "image.npy"), json.loads((out / "run.json").read_text())


@pytest.fixture(scope="module")
def base_render(base_file, tmp_path_factory):
    return _render(base_file, tmp_path_factory.mktemp("base") / "r")


@pytest.mark.gl
def test_file_droplets_without_a_source_render(base_file, base_render):
    img, rec = base_render
    assert rec["scene"]["id"] == io.load(base_file).id and rec["scene"]["source"] == {}
    assert img.shape == (54, 96, 3) and np.isfinite(img).all() and img.std() > 0.01


@pytest.mark.gl
@pytest.mark.parametrize("field", sorted(EDITS) + ["droplets.file"])
def test_every_field_changes_the_render(field, base_file, base_render, tmp_path):
    edit = _other_droplets if field == "droplets.file" else EDITS[field]
    f = _edited(base_file, tmp_path, edit)
    img, rec = _render(f, tmp_path / "r", run=run_cli_here)
    scene = io.load(f)
    assert rec["scene"]["id"] == scene.id != base_render[1]["scene"]["id"]
    if field == "name":                          # a name is not an image, but it is recorded
        assert rec["scene"]["name"] == "renamed" and np.array_equal(img, base_render[0])
        return
    assert img.shape != base_render[0].shape or not np.array_equal(img, base_render[0]), field
    # the render folder holds the scene it rendered
    assert io.load(tmp_path / "r" / "scene.toml").id == scene.id


@pytest.mark.mitsuba
def test_sun_disk_radius_changes_the_ground_truth(base_file, tmp_path):
    f = _edited(base_file, tmp_path, _set("sun.angular_radius_deg", 3.0))
    spp = ["--set", "spp=4", "--set", "coverage_spp=1", "--set", "sun_rays=65536"]
    a, _ = _render(base_file, tmp_path / "a", "mitsuba", *spp)
    b, rec = _render(f, tmp_path / "b", "mitsuba", *spp)
    assert rec["scene"]["id"] == io.load(f).id and not np.array_equal(a, b)


@pytest.mark.gl
@pytest.mark.mitsuba
def test_run_sweep_and_gt_render_the_edited_file(base_file, base_render, tmp_path):
    """The issue's case: ior = 2.5 and fov 20 edited into a file; every command renders that
    scene, records its id and keeps the frozen copy it rendered."""
    edit = lambda d: (_set("material.ior", 2.5)(d), _set("camera.fov_y_deg", 20.0)(d))  # noqa
    f = _edited(base_file, tmp_path, edit)
    want_id = io.load(f).id
    ref, _ = _render(f, tmp_path / "render")
    assert not np.array_equal(ref, base_render[0])

    p = run_cli("run", f, "--backend", "gl-impostor", *FAST, "--gt-spp", "2", "--gt-set",
                "coverage_spp=1", *SMALL_SUN_TABLE, "--no-ablation", "--results", tmp_path,
                "--name", "run")
    assert p.returncode == 0, p.stderr
    s = json.loads((tmp_path / "run" / "summary.json").read_text())
    e = s["point"]["entries"]["gl-impostor"]
    assert s["scene"]["id"] == e["scene"]["id"] == want_id
    assert np.array_equal(np.load(tmp_path / "run" / "gl-impostor" / "image.npy"), ref)
    assert io.load(tmp_path / "run" / "scene.toml").id == want_id
    for g in s["point"]["gt_entries"]:
        assert g["scene"]["id"] == want_id

    p = run_cli("sweep", f, "--backend", "gl-impostor", *FAST, "--no-gt", "--grid",
                "frames=1,2", "--results", tmp_path, "--name", "sw")
    assert p.returncode == 0, p.stderr
    for pt in json.loads((tmp_path / "sw" / "sweep.json").read_text())["points"]:
        d = tmp_path / "sw" / pt["dir"]
        assert pt["entries"]["gl-impostor"]["scene"]["id"] == want_id
        assert np.array_equal(np.load(d / "gl-impostor" / "image.npy"), ref)

    p = run_cli("gt", f, "--target", "0.5", "--shard-spp", "2", "--max-spp", "8",
                "--gt-set", "coverage_spp=1", *SMALL_SUN_TABLE, "--results", tmp_path,
                "--name", "gt")
    assert p.returncode in (0, 1), p.stderr
    # not converged at the cap: it names the cap, not a time budget that did not run out
    assert p.returncode == 0 or "NOT converged (--max-spp 8 reached)" in p.stdout, p.stdout
    conv = json.loads((tmp_path / "gt" / "convergence.json").read_text())
    assert conv["scene"] == want_id
    shard = json.loads((tmp_path / "gt" / "shards" / "shard-1000" / "run.json").read_text())
    assert shard["scene"]["id"] == want_id


@pytest.mark.gl
def test_file_overrides_keep_the_files_fields(tmp_path):
    """--resolution and --particles on a scene file change only what they name."""
    p = run_cli("scene", "new", "cloud", "--particles", "200", "--out", tmp_path / "c.toml")
    assert p.returncode == 0, p.stderr
    f = tmp_path / "c.toml"
    f.write_text(f.read_text().replace("ior = 1.333", "ior = 1.7"))
    s = io.scene_from_arg(str(f), particles=300, resolution=(64, 48))
    assert s.count == 300 and s.material.ior == 1.7 and s.camera.resolution == (64, 48)
    assert s.source["count"] == 300
    nofile = tmp_path / "plain.toml"
    io.save(base_scene(), nofile)
    p = run_cli("render", nofile, "--particles", "10", "--backend", "gl-impostor",
                "--out", tmp_path / "x")
    assert p.returncode == 2 and "--particles" in p.stderr and p.stderr.count("\n") == 1
    s = io.scene_from_arg(str(nofile), resolution=(64, 48))
    assert s.camera.resolution == (64, 48) and s.count == 12


def test_a_partial_camera_table_overrides_only_its_keys(tmp_path):
    f = tmp_path / "g.toml"
    f.write_text('[camera]\nfov_y_deg = 25.0\nresolution = [64, 36]\n'
                 '[droplets]\ngenerator = "rain"\ncount = 50\n')
    s = io.load(f)
    ref = io.scene_from_arg("rain", 50, 0, (64, 36))
    assert s.camera.fov_y_deg == 25.0 and s.camera.position == ref.camera.position
    assert s.camera.resolution == (64, 36) and s.occluders == ref.occluders


@pytest.mark.parametrize("preset", ["tire-spray", "rain", "cloud", "vof",
                                    "hard-cases:near-plane"])
def test_freeze_round_trips_every_preset(preset, tmp_path):
    s = io.scene_from_arg(preset, 300 if preset != "vof" else 50, 4, (64, 36))
    t = io.freeze(s, tmp_path)
    assert io.load_frozen(t, s.id).id == s.id
    assert (tmp_path / "droplets.npz").exists()
