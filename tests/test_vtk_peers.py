"""The VTK peers see the scene the GL backends see: the same opaque scene (camera, occluders,
sky) to SSIM >= 0.99, the same droplet silhouette (mask IoU >= 0.95), pixel-aligned; they are
registered like a third party's backend and run through the CLI like any other."""
from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from backends.base import registry
from harness.score import metrics
from scenes.io import scene_from_arg
from scenes.model import Camera, Droplets
from tests.conftest import run_cli
from tests.gl_helpers import render

pytestmark = [pytest.mark.gl, pytest.mark.vtk]


def _peers():
    return [registry()[n].load() for n in ("vtk-sphere", "vtk-gaussian")]


def _gl():
    return registry()["gl-impostor"].load()


def _null(scene):
    return dataclasses.replace(scene, droplets=Droplets(np.zeros((0, 3)), np.zeros(0)))


def test_the_peers_are_registered_as_entry_points():
    reg = registry()
    for name in ("vtk-sphere", "vtk-gaussian"):
        assert reg[name].value.startswith("backends.vtk_peers:")
        assert reg[name].load().role == "candidate"


def test_the_opaque_scene_matches_gl():
    """Camera, occluder meshes, checker textures and skybox as GL draws them."""
    scene = _null(scene_from_arg("tire-spray", 100, 0, (320, 180)))
    gl = render(scene, _gl()).image
    for cls in _peers():
        f = render(scene, cls)
        assert f.image.shape == gl.shape
        ssim = metrics.ssim(f.image, gl)[0]
        assert ssim >= 0.99, (cls.__name__, ssim)
        assert f.device.startswith("VTK ") and "|" in f.device


def _one_droplet(radius=0.3, offset=(0.07, -0.03)):
    cam = Camera(position=(0.0, 0.6, 2.5), target=(0.0, 0.5, 0.0), resolution=(160, 120),
                 fov_y_deg=35.0)
    base = scene_from_arg("cloud", 1, 0, cam.resolution)
    c = np.array([[offset[0], 0.5 + offset[1], 0.0]])
    return dataclasses.replace(base, camera=cam, droplets=Droplets(c, np.array([radius])))


def _mask(img, null):
    return np.abs(metrics.tonemap(img) - metrics.tonemap(null)).max(axis=-1) > 0.02


def test_one_droplet_has_the_silhouette_gl_draws():
    """GL's silhouette is its coverage (a refracting droplet can look like its background);
    VTK's, the pixels its shaded sphere changes."""
    scene = _one_droplet()
    ref = render(scene, _gl()).coverage > 0.5
    assert 1000 < ref.sum() < ref.size / 2
    yy, xx = np.nonzero(ref)
    for cls in _peers():
        for lighting in ("pbr", "phong"):
            m = _mask(render(scene, cls, lighting=lighting).image,
                      render(_null(scene), cls).image)
            iou = (m & ref).sum() / (m | ref).sum()
            assert iou >= 0.95, (cls.__name__, lighting, iou)
            y, x = np.nonzero(m)                  # pixel-aligned: the same centre
            assert abs(x.mean() - xx.mean()) < 0.5 and abs(y.mean() - yy.mean()) < 0.5


def test_a_run_records_vtk_and_its_renderer(tmp_path):
    p = run_cli("run", "tire-spray", "--particles", "300", "--resolution", "96x54", "--no-gt",
                "--backend", "vtk-sphere", "--backend", "vtk-gaussian", "--set",
                "vtk-gaussian.lighting=phong", "--results", tmp_path, "--name", "v")
    assert p.returncode == 0, p.stderr
    pt = json.loads((tmp_path / "v" / "summary.json").read_text())["point"]
    for name in ("vtk-sphere", "vtk-gaussian"):
        e = pt["entries"][name]
        assert e["status"] == "ok" and e["frame_ms"] > 0, e
        assert e["device"].startswith("VTK 9.") and set(e["stages_ms"]) == {"render",
                                                                            "readback"}
        assert e["machine"]["packages"]["vtk"].startswith("9.")
    assert pt["entries"]["vtk-gaussian"]["settings"]["lighting"] == "phong"
