"""One render job: frozen scene -> backend.prepare (timed) -> warm-up frames -> timed frames ->
image.npy, image.png, run.json in the output folder. Runs inside a worker process
(harness.worker) so a driver or LLVM abort is one failed entry, not a dead run."""
from __future__ import annotations

import dataclasses
import resource
import time
from datetime import datetime, timezone

import numpy as np

from backends.base import load_backend
from scenes import Droplets
from scenes.io import load_frozen
from . import __version__, fingerprint, gt_cache, output
from .images import write_exr
from .metrics import tonemap


def summarize(values) -> dict:
    a = np.asarray(values, np.float64)
    q1, med, q3 = np.percentile(a, [25, 50, 75])
    return {"median": float(med), "iqr": float(q3 - q1), "q1": float(q1), "q3": float(q3),
            "min": float(a.min()),
            "max": float(a.max()), "n": int(a.size)}


def _scene(job):
    """The job's frozen scene (scenes.io.freeze), checked against the id its run recorded;
    job['droplets'] = 'none': the same scene without its droplets (the null image)."""
    scene = load_frozen(job["scene"], job.get("scene_id"))
    if job.get("droplets") == "none":
        scene = dataclasses.replace(scene, droplets=Droplets(np.zeros((0, 3)), np.zeros(0)))
    return scene


def _cache_key(job, scene, backend, settings):
    identity = backend.cache_identity(settings) if job.get("use_cache", True) else None
    return gt_cache.key(scene, job["backend"], settings, identity) if identity else None


def run(job: dict) -> dict:
    if "shards" in job:
        return run_shards(job)
    scene = _scene(job)
    backend = load_backend(job["backend"])()
    settings = backend.settings(job.get("settings", {}))
    ckey = _cache_key(job, scene, backend, settings)
    if ckey and (hit := gt_cache.lookup(ckey)):
        return gt_cache.restore(hit, job["out"])
    t0 = time.perf_counter()
    backend.prepare(scene, settings)
    prepare_ms = (time.perf_counter() - t0) * 1e3
    try:
        return _frames_and_write(job, scene, backend, settings, prepare_ms, ckey, job["out"])
    finally:
        backend.close()


def run_shards(job: dict) -> list[dict]:
    """Several seeds of one scene after a single prepare (Backend.reseed):
    job['shards'] = [{'seed': s, 'coverage_spp': c, 'out': dir}, ...]. Each shard is an
    ordinary job folder and GT cache entry; cached shards are restored, not rendered."""
    scene = _scene(job)
    backend = load_backend(job["backend"])()
    results, todo = {}, []
    for i, sh in enumerate(job["shards"]):
        st = backend.settings({**job.get("settings", {}),
                               **{k: sh[k] for k in ("seed", "coverage_spp") if k in sh}})
        ckey = _cache_key(job, scene, backend, st)
        if ckey and (hit := gt_cache.lookup(ckey)):
            results[i] = gt_cache.restore(hit, sh["out"])
        else:
            todo.append((i, sh, st, ckey))
    if todo:
        t0 = time.perf_counter()
        backend.prepare(scene, todo[0][2])
        prepare_ms = (time.perf_counter() - t0) * 1e3
        try:
            for n, (i, sh, st, ckey) in enumerate(todo):
                if n:
                    backend.reseed(scene, st)
                results[i] = _frames_and_write(job, scene, backend, st,
                                               prepare_ms if n == 0 else 0.0, ckey, sh["out"])
        finally:
            backend.close()
    return [results[i] for i in range(len(job["shards"]))]


def _frames_and_write(job, scene, backend, settings, prepare_ms, ckey, out) -> dict:
    times, stages, frame = [], [], None
    for i in range(settings["warmup"] + settings["frames"]):
        t = time.perf_counter()
        frame = backend.render()            # returns only once the image is read back
        dt = (time.perf_counter() - t) * 1e3
        if i >= settings["warmup"]:
            times.append(dt)
            stages.append(frame.timings_ms)
    coverage = frame.coverage if frame.coverage is not None else backend.extra_coverage()
    stage_names = sorted({k for s in stages for k in s})
    img = frame.image.astype(np.float32)
    ft = summarize(times)
    result = {
        "status": "ok", "backend": job["backend"], "settings": settings,
        "scene": {"id": scene.id, "name": scene.name, "droplets": scene.count,
                  "resolution": list(scene.camera.resolution), "source": scene.source},
        "frame_ms": ft["median"], "frame_ms_iqr": ft["iqr"], "frame_ms_stats": ft,
        "frames_ms": times, "droplets_per_s": scene.count / (ft["median"] / 1e3),
        "stages_ms": {k: summarize([s.get(k, 0.0) for s in stages])["median"]
                      for k in stage_names},
        "prepare_ms": prepare_ms, "counts": frame.counts, "device": frame.device,
        "frame_extra": frame.extra,
        "finite": bool(np.isfinite(img).all()),
        "peak_rss_mib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
        "machine": fingerprint.machine(), "dropbench": __version__,
        "source": fingerprint.source(),
        "finished": datetime.now(timezone.utc).isoformat(timespec="seconds"),
    }
    output.write_npy(f"{out}/image.npy", img)
    write_exr(f"{out}/image.exr", img)
    output.write_png(f"{out}/image.png", tonemap(img))
    if coverage is not None:
        output.write_npy(f"{out}/coverage.npy", coverage.astype(np.float32))
    if ckey:
        result.update(cache_hit=False, cache_key=ckey)
    output.write_json(f"{out}/run.json", result)     # last: its presence marks a finished job
    if ckey:
        gt_cache.store(ckey, out)
    return result
