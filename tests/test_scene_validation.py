"""Every invalid field raises an error that names it; the CLI prints one line, exits 2."""
import numpy as np
import pytest

from scenes import (Box, Camera, Checker, Cylinder, Droplets, Environment, InputError, Material,
                    Plane, Scene, Sun)
from scenes.io import scene_from_dict
from tests.conftest import run_cli

CAM = dict(position=(0, 1, 4), target=(0, 0.5, 0))

BAD = [
    (lambda: Camera(position=(0, float("nan"), 4)), "camera.position[1]"),
    (lambda: Camera(position=(0, 1)), "camera.position"),
    (lambda: Camera(fov_y_deg=0), "camera.fov_y_deg"),
    (lambda: Camera(fov_y_deg=180), "camera.fov_y_deg"),
    (lambda: Camera(resolution=(4, 360)), "camera.resolution"),
    (lambda: Camera(resolution=(640.5, 360)), "camera.resolution"),
    (lambda: Camera(near=0), "camera.near"),
    (lambda: Camera(near=1, far=0.5), "camera.far"),
    (lambda: Camera(position=(0, 0, 0), target=(0, 0, 0)), "camera.target"),
    (lambda: Camera(position=(0, 0, 0), target=(0, 1, 0), up=(0, 1, 0)), "camera.up"),
    (lambda: Camera(up=(0, 0, 0)), "camera.up"),
    (lambda: Sun(direction=(0, 0, 0)), "sun.direction"),
    (lambda: Sun(irradiance=(1, -1, 1)), "sun.irradiance[1]"),
    (lambda: Sun(angular_radius_deg=0), "sun.angular_radius_deg"),
    (lambda: Environment(type="hdr"), "environment.type"),
    (lambda: Environment(intensity=float("inf")), "environment.intensity"),
    (lambda: Material(ior=0.9), "material.ior"),
    (lambda: Material(ior=3.5), "material.ior"),
    (lambda: Material(absorption=(1, 1, -1)), "material.absorption[2]"),
    (lambda: Material(roughness=0), "material.roughness"),
    (lambda: Material(diffuse_weight=2), "material.diffuse_weight"),
    (lambda: Checker(cells=(0, 4)), "texture.cells[0]"),
    (lambda: Plane(center=(0, 0, 0), normal=(0, 0, 0), size=(1, 1)), "plane.normal"),
    (lambda: Plane(center=(0, 0, 0), normal=(0, 1, 0), size=(1, 0)), "plane.size[1]"),
    (lambda: Box(center=(0, 0, 0), size=(1, -1, 1)), "box.size[1]"),
    (lambda: Cylinder(center=(0, 0, 0), axis=(1, 0, 0), radius=0, length=1), "cylinder.radius"),
    (lambda: Droplets(np.zeros((3, 2)), np.ones(3)), "droplets.centers"),
    (lambda: Droplets(np.zeros((3, 3)), np.ones(2)), "droplets.radii"),
    (lambda: Droplets(np.zeros((3, 3)), np.array([1, 0, 1])), "droplets.radii"),
    (lambda: Droplets(np.full((3, 3), np.inf), np.ones(3)), "droplets.centers"),
    (lambda: Scene("s", Camera(**CAM), Droplets([[0, 1, 4.0]], [0.5])), "camera.position"),
]


@pytest.mark.parametrize("make,field", BAD, ids=[f for _, f in BAD])
def test_bad_value_names_field(make, field):
    with pytest.raises(InputError) as e:
        make()
    assert e.value.field == field
    msg = str(e.value)
    assert msg.startswith(field + ":") and "\n" not in msg


def test_valid_scene_constructs():
    s = Scene("ok", Camera(**CAM), Droplets([[0, 0.5, 0]], [0.1]))
    assert s.count == 1 and len(s.id) > 8


def test_unknown_toml_key_is_named():
    with pytest.raises(InputError) as e:
        scene_from_dict({"camera": {"positon": [0, 1, 2]}, "droplets": {"generator": "cloud",
                                                                        "count": 10}})
    assert e.value.field == "camera.positon"
    with pytest.raises(InputError) as e:
        scene_from_dict({"droplets": {"generator": "cloud", "count": 10,
                                      "params": {"radius": 1}}})
    assert e.value.field == "droplets.params.radius"


def test_cli_bad_input_one_line_exit_2(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text('[camera]\nfov_y_deg = -3\n[droplets]\ngenerator = "cloud"\ncount = 10\n')
    for args in (["scene", "new", str(bad), "--out", tmp_path / "x.toml"],
                 ["scene", "new", "nosuch", "--out", tmp_path / "x.toml"],
                 ["scene", "new", "cloud", "--particles", "0", "--out", tmp_path / "x.toml"],
                 ["scene", "new", "cloud", "--resolution", "640by360", "--out",
                  tmp_path / "x.toml"]):
        p = run_cli(*args)
        assert p.returncode == 2, p.stderr
        lines = p.stderr.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("error: "), p.stderr
        assert "Traceback" not in p.stderr
    assert not (tmp_path / "x.toml").exists()
    p = run_cli("scene", "new", str(bad), "--out", tmp_path / "x.toml")
    assert "camera.fov_y_deg" in p.stderr
