"""Bad input, the way users reach it (CLI, files they wrote): one line naming the field, exit
status 2, no traceback, nothing rendered or written; and a property test that accepts only
that or success from malformed scene dicts and CLI values."""
import json

import numpy as np
import pytest
import tomli_w
from hypothesis import HealthCheck, event, example, given, settings, strategies as st

from scenes import InputError, io
from tests.conftest import run_cli, run_cli_here

TINY = ["--particles", "50", "--resolution", "32x18"]
GOOD = {"camera": {"position": [0, 1, 3], "target": [0, 0.8, 0], "resolution": [32, 18]},
        "droplets": {"file": "d.npz"}}


def _npz(folder, name="d.npz", **arrays):
    arrays = arrays or {"centers": np.array([[0, 0.8, 0.0]]), "radii": np.array([0.1])}
    np.savez(folder / name, **arrays)


def _scene_file(folder, doc, name="s.toml"):
    f = folder / name
    f.write_text(tomli_w.dumps(doc) if isinstance(doc, dict) else doc)
    return f


def _with(path, value, doc=GOOD):
    d = json.loads(json.dumps(doc))
    *keys, last = path.split(".")
    t = d
    for k in keys:
        if not isinstance(t.get(k), dict):
            t[k] = {}
        t = t[k]
    t[last] = value
    return d


# (name, scene document or raw TOML text, the field the error must name)
BAD_FILES = [
    ("count 10^11", {"droplets": {"generator": "cloud", "count": 10**11}}, "droplets.count"),
    ("count of 400 digits", '[droplets]\ngenerator = "cloud"\ncount = ' + "9" * 400 + "\n",
     "droplets.count"),
    ("fov of 400 digits", "[camera]\nfov_y_deg = " + "9" * 400 + '\n[droplets]\n'
     'generator = "cloud"\ncount = 10\n', "camera.fov_y_deg"),
    ("occluder without center", _with("occluders", [{"type": "box", "size": [1, 1, 1]}]),
     "occluders[0].center"),
    ("occluder of unknown type", _with("occluders", [{"type": "sphere"}]), "occluders[0].type"),
    ("param of wrong type", {"droplets": {"generator": "cloud", "count": 10,
                                          "params": {"extent": "big"}}},
     "droplets.params.extent"),
    ("param of wrong sign", {"droplets": {"generator": "tire-spray", "count": 10,
                                          "params": {"speed": -3}}}, "droplets.params.speed"),
    ("params not a table", {"droplets": {"generator": "cloud", "count": 10, "params": 3}},
     "droplets.params"),
    ("resolution = 160 with a generator", {"camera": {"resolution": 160},
                                           "droplets": {"generator": "cloud", "count": 10}},
     "camera.resolution"),
    ("count as float", {"droplets": {"generator": "cloud", "count": 1500.5}}, "droplets.count"),
    ("seed negative", {"droplets": {"generator": "cloud", "count": 10, "seed": -1}},
     "droplets.seed"),
    ("unknown generator", {"droplets": {"generator": "fog", "count": 10}},
     "droplets.generator"),
    ("unknown key beside file", _with("droplets.fiel", "x.npz"), "droplets.fiel"),
    ("fov = true", _with("camera.fov_y_deg", True), "camera.fov_y_deg"),
    ("segments = 9.7", _with("occluders", [{"type": "cylinder", "center": [0, 0, 0],
                                            "axis": [0, 1, 0], "radius": 1, "length": 1,
                                            "segments": 9.7}]), "occluders[0].segments"),
    ("cells as floats", _with("occluders", [{"type": "box", "center": [0, 0, -3],
                                             "size": [1, 1, 1],
                                             "texture": {"cells": [2.5, 2]}}]),
     "occluders[0].texture.cells[0]"),
    ("absorption 1e300", _with("material.absorption", [1e300, 1, 1]),
     "material.absorption[0]"),
    ("irradiance 1e300", _with("sun.irradiance", [1e300, 1, 1]), "sun.irradiance[0]"),
    ("camera position 1e300", _with("camera.position", [1e300, 1, 3]), "camera.position[0]"),
    ("vector as string", _with("camera.target", "origin"), "camera.target"),
    ("name escapes nothing but must be text", _with("name", 5), "name"),
    ("unknown top-level", _with("lights", {}), "lights"),
    ("file not a string", _with("droplets.file", 3), "droplets.file"),
    ("not TOML", "camera = [\n", "scene"),
]


@pytest.mark.parametrize("name,doc,field", BAD_FILES, ids=[b[0] for b in BAD_FILES])
def test_bad_scene_file_is_one_line_naming_the_field(name, doc, field, tmp_path):
    _npz(tmp_path)
    f = _scene_file(tmp_path, doc)
    with pytest.raises(InputError) as e:
        io.load(f)
    assert e.value.field == field, str(e.value)
    assert "\n" not in str(e.value) and len(str(e.value)) < 300


BAD_NPZ = [
    ("a .npy, not an .npz", "npy", "droplets.file"),
    ("strings", {"centers": np.array([["a", "b", "c"]]), "radii": np.array(["r"])},
     "droplets.centers"),
    ("complex", {"centers": np.zeros((2, 3), complex) + 1j, "radii": np.ones(2)},
     "droplets.centers"),
    ("no droplets", {"centers": np.zeros((0, 3)), "radii": np.zeros(0)}, "droplets.file"),
    ("no radii", {"centers": np.zeros((2, 3))}, "droplets.file"),
    ("wrong shape", {"centers": np.zeros((2, 2)), "radii": np.ones(2)}, "droplets.centers"),
    ("NaN radius", {"centers": np.zeros((2, 3)), "radii": np.array([0.1, np.nan])},
     "droplets.radii"),
    ("missing file", None, "droplets.file"),
    ("not a zip", "garbage", "droplets.file"),
]


@pytest.mark.parametrize("name,arrays,field", BAD_NPZ, ids=[b[0] for b in BAD_NPZ])
def test_bad_droplet_file_is_named(name, arrays, field, tmp_path):
    if arrays == "npy":
        np.save(tmp_path / "d.npz.npy", np.zeros((3, 3)))
        (tmp_path / "d.npz.npy").rename(tmp_path / "d.npz")
    elif arrays == "garbage":
        (tmp_path / "d.npz").write_bytes(b"not a zip at all")
    elif arrays is not None:
        np.savez(tmp_path / "d.npz", **arrays)
    f = _scene_file(tmp_path, GOOD)
    p = run_cli("render", f, "--backend", "gl-impostor", "--out", tmp_path / "out")
    assert p.returncode == 2, p.stderr
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"error: {field}:"), p.stderr
    assert not (tmp_path / "out" / "image.npy").exists()


# CLI values checked before any work (the scene is tiny; an accepted value would render)
BAD_ARGS = [
    ["run", "cloud", *TINY, "--gt-spp", "0"],
    ["run", "cloud", *TINY, "--gt-set", "spp=nan"],
    ["run", "cloud", *TINY, "--gt-set", "max_depth=1"],
    ["run", "cloud", *TINY, "--timeout", "-1"],
    ["run", "cloud", *TINY, "--timeout", "inf"],
    ["run", "cloud", *TINY, "--gt-target", "1.5"],
    ["run", "cloud", *TINY, "--gt-target", "0.9", "--gt-max-spp", "8", "--gt-spp", "16"],
    ["run", "cloud", *TINY, "--gt-target", "0.9", "--gt-set", "spp=4"],
    ["run", "cloud", *TINY, "--no-gt", "--task-resources", "GPU=abc"],
    ["run", "cloud", *TINY, "--no-gt", "--name", "../../x"],
    ["run", "cloud", *TINY, "--no-gt", "--name", "/tmp/abs"],
    ["run", "cloud", *TINY, "--no-gt", "--name", ".hidden"],
    ["run", "cloud", *TINY, "--no-gt", "--set", "frames=inf"],
    ["run", "cloud", *TINY, "--no-gt", "--set", "warmup=1e400"],
    ["run", "cloud", "--particles", "100000000000", "--no-gt"],
    ["run", "cloud", "--particles", "1500.5", "--no-gt"],
    ["run", "cloud", "--seed", "-1", "--no-gt"],
    ["run", "cloud", "--resolution", "0x0", "--no-gt"],
    ["run", "cloud", "--resolution", "20000x10", "--no-gt"],
    ["sweep", "cloud", *TINY, "--no-gt", "--grid", "particles=0"],
    ["sweep", "cloud", *TINY, "--no-gt", "--grid", "particles=1e11"],
    ["sweep", "cloud", *TINY, "--no-gt", "--grid", "particles=1500.5"],
    ["sweep", "cloud", *TINY, "--no-gt", "--grid", "particles=../../x"],
    ["sweep", "cloud", *TINY, "--no-gt", "--grid", "seed=-1"],
    ["sweep", "cloud", *TINY, "--no-gt", "--grid", "resolution=0x0"],
    ["sweep", "cloud", *TINY, "--no-gt", "--grid", "culling=../../x"],
    ["sweep", "cloud", *TINY, "--no-gt", "--grid", "lod_px="],
    ["gt", "cloud", *TINY, "--target", "1.5"],
    ["gt", "cloud", *TINY, "--shard-spp", "0"],
    ["gt", "cloud", *TINY, "--max-spp", "-1"],
    ["gt", "cloud", *TINY, "--workers", "-1"],
    ["gt", "cloud", *TINY, "--workers", "0"],
    ["knobs", "cloud", *TINY, "--shards", "0"],
    ["render", "cloud", *TINY, "--backend", "gl-tess", "--set", "lod_px=nan", "--out", "OUT"],
    ["render", "cloud", *TINY, "--backend", "nosuch", "--out", "OUT"],
    ["report", "/nonexistent"],
    ["compare", "/nonexistent", "/nonexistent"],
    ["scene", "new", "cloud", "--particles", "0", "--out", "OUT.toml"],
    ["scene", "new", "cloud", "--out", "OUT.npz"],
    ["run", "nosuch-preset", "--no-gt"],
    ["run", "hard-cases:nosuch", "--no-gt"],
    ["run", "missing.toml", "--no-gt"],
]


@pytest.mark.parametrize("args", BAD_ARGS, ids=[" ".join(a) for a in BAD_ARGS])
def test_bad_cli_value_fails_before_work(args, tmp_path):
    args = [str(tmp_path / "o") if a == "OUT" else str(tmp_path / a) if a.startswith("OUT.")
            else a for a in args]
    if args[0] in ("run", "sweep", "gt", "knobs"):
        args += ["--results", str(tmp_path / "results")]
    p = run_cli_here(*args)      # in process; the tests below and the property test spawn it
    assert p.returncode == 2, (p.returncode, p.stderr[-2000:])
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), p.stderr
    assert not list(tmp_path.rglob("*.npy")) and not list(tmp_path.rglob("run.json"))


def test_unwritable_results_fail_before_work(tmp_path):
    (tmp_path / "afile").write_text("")
    for results in (tmp_path / "afile" / "sub", "/proc/dropbench-results"):
        p = run_cli("run", "cloud", *TINY, "--no-gt", "--backend", "gl-impostor",
                    "--results", results)
        assert p.returncode == 2 and p.stderr.startswith("error: --results:"), p.stderr
        assert p.stderr.count("\n") == 1


def test_damaged_records_are_one_line(tmp_path):
    d = tmp_path / "run"
    d.mkdir()
    (d / "summary.json").write_text('{"point": ')
    for args in (["report", d], ["compare", d, d]):
        p = run_cli(*args)
        assert p.returncode == 2 and p.stderr.count("\n") == 1 and "damaged" in p.stderr, \
            p.stderr
    (d / "summary.json").write_text('{"point": {"entries": 3}}')
    p = run_cli("report", d)
    assert p.returncode == 2 and "Traceback" not in p.stderr


# --- property tests ---------------------------------------------------------------------

_leaf = st.one_of(st.none(), st.booleans(), st.integers(-10**30, 10**30),
                  st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=8),
                  st.lists(st.floats(-1e6, 1e6), max_size=4),
                  st.lists(st.integers(-5, 5000), max_size=3))
_value = st.recursive(_leaf, lambda c: st.one_of(st.lists(c, max_size=3),
                                                 st.dictionaries(st.text(max_size=6), c,
                                                                 max_size=3)), max_leaves=8)
_PATHS = ["camera.position", "camera.target", "camera.up", "camera.fov_y_deg",
          "camera.resolution", "camera.near", "camera.far", "sun.direction", "sun.irradiance",
          "sun.angular_radius_deg", "environment.type", "environment.zenith",
          "environment.intensity", "material.ior", "material.absorption",
          "material.roughness", "material.diffuse_weight", "droplets.file",
          "droplets.generator", "droplets.count", "droplets.seed", "droplets.params",
          "droplets.source", "occluders", "name", "camera", "sun", "droplets", "extra"]


@settings(max_examples=300, deadline=None, suppress_health_check=list(HealthCheck))
@given(edits=st.lists(st.tuples(st.sampled_from(_PATHS), _value), min_size=1, max_size=4),
       generator=st.booleans())
@example(edits=[("camera", {"\n": None})], generator=False)    # a key with a line break
def test_property_malformed_scene_dicts_raise_input_error_only(edits, generator, tmp_path):
    _npz(tmp_path)
    doc = json.loads(json.dumps(GOOD))
    if generator:
        doc["droplets"] = {"generator": "cloud", "count": 20}
    for path, value in edits:
        doc = _with(path, value, doc) if "." in path else {**doc, path: value}
    if isinstance(doc.get("droplets"), dict) and isinstance(doc["droplets"].get("count"), int):
        doc["droplets"]["count"] = min(doc["droplets"]["count"], 5000)   # keep it quick
    try:
        io.scene_from_dict(doc, tmp_path)
    except InputError as e:
        assert "\n" not in str(e) and str(e).startswith(e.field + ":")


_junk = st.one_of(st.integers(-10**12, 10**12).map(str),
                  st.floats(allow_nan=True, allow_infinity=True).map(repr),
                  st.sampled_from(["", "x", "1e400", "-0", "nan", "../x", "2x2", "0x0", "GPU=abc",
                                   "a=b=c", "inf", "/abs", ".hidden"]))
# a plausible value per flag, so that about half the examples are valid throughout
_VALID = {"--particles": ["100", "200"], "--seed": ["0", "7"], "--resolution": ["64x36"],
          "--gt-spp": ["8"], "--gt-target": ["0.9"], "--gt-max-spp": ["64"],
          "--gt-time-budget": ["30"], "--timeout": ["60"], "--workers": ["1"],
          "--task-resources": ["GPU=1"], "--name": ["n1"], "frames": ["2"], "warmup": ["0"],
          "lod_px": ["1"], "culling": ["cascade"], "supersample": ["2"], "peel_layers": ["2"],
          "spp": ["4"], "nosuch": ["1"]}


def _pairs(keys):
    return st.sampled_from(keys).flatmap(lambda k: st.tuples(
        st.just(k), st.one_of(st.sampled_from(_VALID[k]), st.sampled_from(_VALID[k]),
                              st.sampled_from(_VALID[k]), _junk)))


_FLAGS = ["--particles", "--seed", "--resolution", "--gt-spp", "--gt-target", "--gt-max-spp",
          "--gt-time-budget", "--timeout", "--workers", "--task-resources", "--name"]
_SETS = ["frames", "warmup", "lod_px", "culling", "supersample", "peel_layers", "spp",
         "nosuch"]


@settings(max_examples=150, deadline=None, suppress_health_check=list(HealthCheck))
@pytest.mark.gl
@given(flags=st.lists(_pairs(_FLAGS), max_size=4, unique_by=lambda p: p[0]),
       sets=st.lists(_pairs(_SETS[:6]) | _pairs(_SETS), max_size=2),
       gt=st.booleans())
def test_property_cli_values_give_input_error_or_start_work(flags, sets, gt, tmp_path,
                                                             monkeypatch, capsys):
    """`run` with random values: it either exits 2 with one line before any work, or reaches
    the rendering stage (stubbed here) with everything validated."""
    from harness import cli
    from harness.run import points
    reached = []
    monkeypatch.setattr(points, "run_point", lambda *a, **k: reached.append(a) or
                        {"entries": {}, "gt_status": None, "noise_floor": None})
    monkeypatch.setattr(cli, "_cluster", _no_cluster)
    monkeypatch.setattr("harness.report.page.write_run", lambda d, s: d / "report.html")
    argv = ["--quiet", "run", "cloud", "--backend", "gl-impostor",
            "--results", str(tmp_path / "r")]
    for flag, v in flags:
        if flag == "--particles" and v.lstrip("-").isdigit() and 0 < int(v) < 10**7:
            v = str(min(int(v), 500))                       # valid counts stay cheap
        argv += [flag, v]
    argv += [x for k, v in sets for x in ("--set", f"{k}={v}")]
    if not gt:
        argv.append("--no-gt")
    with pytest.raises(SystemExit) as e:
        cli.main(argv)
    err = capsys.readouterr().err
    if e.value.code == 2:
        assert err.count("\n") == 1 and err.startswith("error: "), err
        assert not reached
    else:
        assert e.value.code in (0, 1), err
        assert reached
        event("reached the render stage")


def _no_cluster(a, wanted=True):
    from contextlib import nullcontext
    return nullcontext(None)
