"""Culling in gl-tess: the same image as no culling, a superset of the visible droplets,
and the surface-crossing case measured."""
import numpy as np
import pytest

from backends.gl_tess import GLTessBackend
from scenes.generators import generate
from scenes.shapes import ray_mesh_t
from scenes.visibility import surface_crossing
from tests.gl_helpers import CULLING_MODES as MODES, render

pytestmark = pytest.mark.gl


@pytest.mark.parametrize("name", ["tire-spray", "rain"])
def test_every_mode_gives_the_image_of_none(name):
    from harness.score.metrics import droplet_mask, ssim
    scene = generate(name, 6000, seed=1, resolution=(320, 180))
    assert not surface_crossing(scene).any()
    base = render(scene, composite="transmit", peel_layers=4)
    mask = droplet_mask(base.coverage)
    for mode in MODES:
        fr = render(scene, composite="transmit", peel_layers=4, culling=mode)
        diff = np.abs(fr.image - base.image).max()
        assert diff <= 1e-6 * max(1.0, float(base.image.max())), (mode, diff)
        assert ssim(fr.image, base.image, mask)[1] >= 0.999
        passes = fr.counts["culling_passes"]
        assert passes[0]["culled"] > 0 and passes[0]["kept"] + passes[0]["culled"] == 6000
        if mode == "cascade":
            assert fr.counts["layers_used"] <= len(passes) <= fr.counts["layers_used"] + 1
            assert all(p["kept"] <= p["input"] for p in passes)
            assert passes[-1]["kept"] < passes[0]["kept"]


def _visible_droplets(scene, size):
    """Exact CPU visibility: a droplet is visible if at some pixel centre its sphere is hit
    before any occluder (float64, every pixel of its screen bounds)."""
    cam = scene.camera
    w, h = size
    P = cam.project(scene.droplets.centers)
    f = 0.5 * h / np.tan(np.radians(cam.fov_y_deg) / 2)
    scale = w / cam.resolution[0]
    eye = np.asarray(cam.position, np.float64)
    meshes = [o.mesh() for o in scene.occluders]
    vis = np.zeros(scene.count, bool)
    for i, (c, r) in enumerate(zip(scene.droplets.centers.astype(np.float64),
                                   scene.droplets.radii.astype(np.float64))):
        z = P[i, 2]
        if z <= cam.near:
            continue
        rad = 3 + 2 * r * f / max(z - r, 1e-3)
        cx, cy = P[i, 0] * scale, P[i, 1] * scale
        xs = np.arange(max(0, int(cx - rad)), min(w, int(cx + rad) + 1))
        ys = np.arange(max(0, int(cy - rad)), min(h, int(cy + rad) + 1))
        if not len(xs) or not len(ys):
            continue
        gx, gy = np.meshgrid(xs + 0.5, ys + 0.5)
        d = cam.pixel_rays(gx.ravel() / scale, gy.ravel() / scale)
        oc = eye - c
        b = d @ oc
        disc = b * b - (oc @ oc - r * r)
        hit = disc >= 0
        if not hit.any():
            continue
        t = -b[hit] - np.sqrt(disc[hit])
        occ = np.full(t.shape, np.inf)
        for p, _, fc in meshes:
            occ = np.minimum(occ, ray_mesh_t(eye, d[hit], p, fc))
        vis[i] = bool((t < occ).any())
    return vis


@pytest.mark.parametrize("mode", MODES)
def test_kept_set_is_a_superset_of_the_visible(mode):
    scene = generate("tire-spray", 400, seed=3, resolution=(160, 90), params={"radius_mm": 12})
    b = GLTessBackend()
    # one layer: the first pass's list is the last (the cascade's later passes overwrite it)
    b.prepare(scene, b.settings({"culling": mode, "composite": "transmit", "peel_layers": 1,
                                 "warmup": 0}))
    b.render()
    kept = b.kept_ids(0)
    size = b.size
    b.close()
    visible = np.flatnonzero(_visible_droplets(scene, size))
    assert np.isin(visible, kept).all(), np.setdiff1d(visible, kept)[:10]
    assert len(kept) < scene.count                   # and it does cull something
    assert len(visible) > 50


def test_surface_crossing_case_is_detected_and_does_not_pop():
    """The paper's one-pixel test lets droplets that cross a surface pop; the footprint test
    here keeps them (their nearest point is in front of the surface), so even this case
    renders as without culling. The crossing droplets are counted."""
    scene = generate("hard-cases", 60, seed=0, params={"case": "crossing"},
                     resolution=(320, 180))
    crossing = surface_crossing(scene)
    assert crossing.sum() >= 50
    base = render(scene, composite="transmit", peel_layers=4)
    for mode in MODES:
        fr = render(scene, composite="transmit", peel_layers=4, culling=mode, count_crossing=1)
        assert np.abs(fr.image - base.image).max() <= 1e-6, mode
        assert fr.counts["surface_crossing"] == int(crossing.sum())
    fr = render(scene, composite="transmit", peel_layers=4, culling="cascade")
    assert fr.counts["surface_crossing"] is None            # not asked: not computed


def test_small_px_culls_by_projected_size():
    scene = generate("hard-cases", 500, seed=0, params={"case": "subpixel-far"},
                     resolution=(320, 180))
    fr = render(scene, culling="none", small_px=0.005)     # about the median radius here
    p = fr.counts["culling_passes"][0]
    assert 0 < p["culled"] < 500
    fr2 = render(scene, culling="none", small_px=100)
    assert fr2.counts["culling_passes"][0]["kept"] == 0 and fr2.counts["primitives"] == 0


@pytest.mark.parametrize("backend", ["gl-tess", "gl-impostor"])
def test_adaptive_peeling_drops_only_what_cannot_show(backend):
    """peel_epsilon: with the sun off, everything behind a pixel adds at most its
    transmittance x the brightest background radiance (Fresnel and absorption conserve
    energy), so the image may move by at most epsilon; with strongly absorbing droplets the
    later layers and the cascade's lists shrink; a tiny epsilon changes nothing."""
    from dataclasses import replace

    from backends.gl_impostor import GLImpostorBackend
    from scenes import Sun
    cls = {"gl-tess": GLTessBackend, "gl-impostor": GLImpostorBackend}[backend]
    base = generate("tire-spray", 3000, 5, resolution=(320, 180), params={"radius_mm": 10})
    scene = replace(base, sun=Sun(irradiance=(0.0, 0.0, 0.0)),
                    material=replace(base.material, absorption=(300.0, 200.0, 150.0)))
    kw = dict(composite="transmit", peel_layers=4, culling="cascade")
    full = render(scene, backend=cls, **kw)
    assert full.counts["layers_used"] >= 3
    tiny = render(scene, backend=cls, peel_epsilon=1e-7, **kw)
    assert np.abs(tiny.image - full.image).max() <= 1e-6
    eps = 0.02
    ada = render(scene, backend=cls, peel_epsilon=eps, **kw)
    assert np.abs(ada.image - full.image).max() <= eps * 1.001
    assert sum(ada.counts["samples_per_layer"][1:]) < 0.7 * sum(full.counts["samples_per_layer"][1:])
    kept = lambda f: sum(p["kept"] for p in f.counts["culling_passes"][1:])   # noqa: E731
    assert kept(ada) < kept(full)
    assert "ADAPTIVE_PEEL" in ada.extra["defines"] and "ADAPTIVE_PEEL" not in full.extra["defines"]


@pytest.mark.parametrize("backend", ["gl-tess", "gl-impostor"])
@pytest.mark.parametrize("mode", MODES)
def test_the_compute_stage_keeps_the_droplets_transform_feedback_keeps(backend, mode):
    """cull_stage = compute runs the same test (shaders/cull_test.glsl) in a compute shader:
    every pass keeps the same set of droplets as transform feedback (in another order), with
    small_px and adaptive peeling too, and the image is the same. (The cascade's lists
    ping-pong, so pass k is read from a frame of k + 1 layers.)"""
    from backends.gl_impostor import GLImpostorBackend
    cls = {"gl-tess": GLTessBackend, "gl-impostor": GLImpostorBackend}[backend]
    scene = generate("tire-spray", 6000, seed=2, resolution=(320, 180))

    def run(stage, layers):
        b = cls()
        b.prepare(scene, b.settings(dict(composite="transmit", peel_layers=layers,
                                         culling=mode, small_px=0.3, peel_epsilon=1e-3,
                                         cull_stage=stage, warmup=0, frames=1)))
        try:
            fr = b.render()
            return fr, b.kept_ids(len(fr.counts["culling_passes"]) - 1)
        finally:
            b.close()
    for layers in (1, 2, 3, 4) if mode == "cascade" else (4,):
        (fa, ka), (fb, kb) = run("feedback", layers), run("compute", layers)
        assert fa.counts["culling_passes"] == fb.counts["culling_passes"]
        assert 0 < len(ka) < 6000 and len(fa.counts["culling_passes"]) == \
            (min(layers, fa.counts["layers_used"] + 1) if mode == "cascade" else 1)
        np.testing.assert_array_equal(ka, kb, err_msg=f"{layers} layers")
        # the draw order differs: only exact depth ties could resolve differently
        assert (np.abs(fa.image - fb.image).max(-1) > 1e-6).mean() <= 1e-4
