"""Regression benchmarks: backend x scene x size x culling, pedantic, GL/Dr.Jit work finished
inside the timed target (render() returns only once the image is read back). Each record
carries droplets/s, primitives, kept/culled and the device string, and the droplet-region
SSIM against a cached ground truth when one exists, so speed and accuracy regress together.
10^4 and 10^5 are marked slow, 10^6 heavy; `dropbench bench` runs them with real rounds."""
import os
import time

import numpy as np
import pytest

from backends.base import load_backend
from scenes.generators import generate
from tests.benchmarks.conftest import ROUNDS, SEEDED, WARMUP

SIZES = [pytest.param(1000, id="1e3"), pytest.param(10_000, id="1e4", marks=pytest.mark.slow),
         pytest.param(100_000, id="1e5", marks=pytest.mark.slow),
         pytest.param(1_000_000, id="1e6", marks=pytest.mark.heavy)]


def _gt_ssim(scene, image):
    """Droplet SSIM against a cached GT of this scene (run/sweep defaults), if one exists."""
    from harness.jobs import cache as gt_cache
    from harness.score import metrics
    from backends.mitsuba.backend import MitsubaBackend
    try:
        b = MitsubaBackend()
        st = b.settings({"spp": 64, "seed": 0})
        hit = gt_cache.lookup(gt_cache.key(scene, "mitsuba", st, b.cache_identity(st)))
    except Exception:                    # no Mitsuba here: speed only
        return None
    if hit is None:
        return None
    ref = np.load(hit / "image.npy")
    cov = np.load(hit / "coverage.npy") if (hit / "coverage.npy").exists() else None
    mask = metrics.droplet_mask(cov) if cov is not None else None
    return metrics.ssim(image, ref, mask)[1]


def _store_image(name, image):
    """DROPBENCH_BENCH_IMAGES=DIR: the frame's hash and a 4x-downsampled copy, for the image
    gate (harness.regress.bench.image_ssim); returns the file name, or None."""
    folder = os.environ.get("DROPBENCH_BENCH_IMAGES")
    if not folder:
        return None
    import hashlib
    img = np.ascontiguousarray(image, np.float32)
    if SEEDED == "tint":                 # a planted image change, for the image gate's test
        img = img * np.float32(1.08)
    h, w = (img.shape[0] // 4) * 4, (img.shape[1] // 4) * 4
    small = img[:h, :w].reshape(h // 4, 4, w // 4, 4, 3).mean(axis=(1, 3))
    f = hashlib.sha1(name.encode()).hexdigest()[:16] + ".npz"
    os.makedirs(folder, exist_ok=True)
    np.savez_compressed(os.path.join(folder, f), small=small.astype(np.float16),
                        sha256=hashlib.sha256(img.tobytes()).hexdigest())
    return f


def _bench(benchmark, backend, scene, settings):
    b = load_backend(backend)()
    st = b.settings({**settings, "warmup": 0, "frames": 1})
    if SEEDED == "no-culling" and st.get("culling") == "cascade":
        st["culling"] = "none"                   # the planted regression
    b.prepare(scene, st)
    frames = []
    try:
        benchmark.pedantic(lambda: frames.append(b.render()), rounds=ROUNDS,
                           warmup_rounds=WARMUP, iterations=1)
    finally:
        b.close()
    fr = frames[-1]
    med = benchmark.stats.stats.median if benchmark.stats else None
    benchmark.extra_info["image"] = _store_image(benchmark.name, fr.image)
    passes = fr.counts.get("culling_passes", [])
    benchmark.extra_info.update(
        droplets=scene.count, device=fr.device, primitives=fr.counts.get("primitives"),
        kept=[p["kept"] for p in passes], culled=[p["culled"] for p in passes],
        droplets_per_s=scene.count / med if med else None,
        ssim_droplets=_gt_ssim(scene, fr.image))
    assert np.isfinite(fr.image).all()


@pytest.mark.gl
@pytest.mark.parametrize("culling", ["none", "cascade"])
@pytest.mark.parametrize("size", SIZES)
@pytest.mark.parametrize("scene_name", ["tire-spray", "cloud"])
@pytest.mark.parametrize("backend", ["gl-tess", "gl-impostor"])
def test_gl(benchmark, backend, scene_name, size, culling):
    scene = generate(scene_name, size, 0)
    _bench(benchmark, backend, scene, {"culling": culling, "composite": "transmit",
                                       "peel_layers": 4})


@pytest.mark.gl
@pytest.mark.parametrize("variant", [
    pytest.param({"impostor": "quad", "shade_lod_px": 0}, id="quad"),
    pytest.param({"shade_lod_px": 0}, id="sprite"), pytest.param({}, id="sprite-defaults"),
    pytest.param({"shade_lod_px": 0, "local_env": "trace", "sun_shadow": "occluders"},
                 id="sprite-trace"),
    pytest.param({"shade_lod_px": 4, "shade_lod_env": "pixel"}, id="sprite-lod4-envpixel"),
    pytest.param({"coverage": "analytic"}, id="sprite-analytic"),
    pytest.param({"coverage": "analytic", "depth_order": "abuffer"},
                 id="sprite-analytic-abuffer"),
    pytest.param({"shade_lod_px": 4}, id="sprite-lod4"),
    pytest.param({"shade_lod_px": 4, "culling": "cascade"}, id="sprite-lod4-cascade"),
    pytest.param({"shade_lod_px": 4, "culling": "cascade", "cull_stage": "compute"},
                 id="sprite-lod4-cascade-compute")])
@pytest.mark.parametrize("size", SIZES)
def test_impostor_speed(benchmark, size, variant):
    """#17's configurations at 1280x720 on tire spray, the default composite: the geometry
    shader against the point sprite (the paper's full model, shade_lod_px=0), the defaults,
    the shading level of detail (the environment per pixel, or per droplet from its
    table: the default), the exact local scene per pixel (#15's accuracy front), and
    analytic coverage through the peel layers or the A-buffer (#15: its price against the
    defaults)."""
    scene = generate("tire-spray", size, 0, resolution=(1280, 720))
    _bench(benchmark, "gl-impostor", scene, variant)


@pytest.mark.gl
@pytest.mark.parametrize("variant", [
    pytest.param({"shade_lod_px": 0}, id="full"), pytest.param({}, id="defaults"),
    pytest.param({"shade_lod_px": 4, "shade_lod_env": "pixel"}, id="lod4-envpixel"),
    pytest.param({"shade_lod_px": 4}, id="lod4"),
    pytest.param({"shade_lod_px": 4, "culling": "cascade"}, id="lod4-cascade"),
    pytest.param({"shade_lod_px": 4, "culling": "cascade", "cull_stage": "compute"},
                 id="lod4-cascade-compute")])
@pytest.mark.parametrize("size", SIZES)
def test_tess_lod_speed(benchmark, size, variant):
    scene = generate("tire-spray", size, 0, resolution=(1280, 720))
    _bench(benchmark, "gl-tess", scene, variant)


@pytest.mark.gl
@pytest.mark.vtk
@pytest.mark.parametrize("size", SIZES)
@pytest.mark.parametrize("backend", ["vtk-sphere", "vtk-gaussian"])
def test_vtk_peer(benchmark, backend, size):
    """The peers on the GL benchmarks' tire spray, as the demo runs them (PBR + IBL)."""
    _bench(benchmark, backend, generate("tire-spray", size, 0), {})


@pytest.mark.mitsuba
@pytest.mark.parametrize("size", SIZES[:2])
def test_mitsuba(benchmark, size):
    scene = generate("tire-spray", size, 0, resolution=(320, 180))
    # the orders table's size changes its preparation (19 s at the default 2^21 rays on 2
    # cores), not the frame that is timed
    _bench(benchmark, "mitsuba", scene, {"spp": 4, "coverage_spp": 0, "sun_rays": 1 << 16})


def test_control(benchmark):
    """Fixed CPU work: the yardstick that tells a slower machine from slower code."""
    a = np.random.default_rng(0).random((256, 256))

    def work():
        x = a
        for _ in range(20):
            x = np.tanh(x @ a / 256.0)
        return x
    benchmark.pedantic(work, rounds=max(ROUNDS, 1), warmup_rounds=WARMUP, iterations=1)
    benchmark.extra_info.update(control=True, when=time.time())


@pytest.mark.parametrize("size", [pytest.param(1000, id="1e3"),
                                  pytest.param(1_000_000, id="1e6", marks=pytest.mark.slow)])
@pytest.mark.parametrize("name", ["tire-spray", "rain", "cloud"])
def test_generate(benchmark, name, size):
    """Scene generation (the target: 10^6 droplets well under a second)."""
    s = benchmark.pedantic(lambda: generate(name, size, 0), rounds=max(ROUNDS, 1),
                           warmup_rounds=WARMUP, iterations=1)
    assert s.count == size
