"""One render job, read straight through: frozen scene -> backend -> cache lookup -> prepare
(timed) -> warm-up and timed frames -> image.npy, image.exr, image.png, coverage.npy, run.json
in the output folder -> cache. Runs inside a worker process (harness.jobs.worker) so a
driver or LLVM abort is one failed entry, not a dead run."""
from __future__ import annotations

import dataclasses
import resource
import time
from datetime import datetime, timezone

import numpy as np

from backends.base import load_backend
from backends.display import tonemap
from scenes import Droplets
from scenes.io import load_frozen
from harness import __version__
from harness.jobs import cache, fingerprint, output


def summarize(values) -> dict:
    a = np.asarray(values, np.float64)
    q1, med, q3 = np.percentile(a, [25, 50, 75])
    return {"median": float(med), "iqr": float(q3 - q1), "q1": float(q1), "q3": float(q3),
            "min": float(a.min()),
            "max": float(a.max()), "n": int(a.size)}


def _scene(job):
    """The job's frozen scene (scenes.io.freeze), checked against the id its run recorded,
    and the scene whose droplets the scores read: the same one, except for
    job['droplets'] = 'none' (the null image: rendered without its droplets, read where they
    were)."""
    scene = load_frozen(job["scene"], job.get("scene_id"))
    if job.get("droplets") == "none":
        return dataclasses.replace(scene, droplets=Droplets(np.zeros((0, 3)),
                                                            np.zeros(0))), scene
    return scene, scene


def _cache_key(job, scene, read, backend, settings):
    identity = backend.cache_identity(settings) if job.get("use_cache", True) else None
    if identity and read is not scene:
        identity = {**identity, "read_where": read.id}       # where its samples went
    return cache.key(scene, job["backend"], settings, identity) if identity else None


def run(job: dict) -> dict | list[dict]:
    """job: {'scene', 'scene_id', 'backend', 'settings', 'out'}; or 'shards' = [{'seed': s,
    'coverage_spp': c, 'out': dir}, ...] instead of 'out': several seeds of one scene after a
    single prepare (Backend.reseed), each an ordinary job folder and cache entry."""
    scene, read = _scene(job)
    backend = load_backend(job["backend"])()
    shards = job["shards"] if "shards" in job else [{"out": job["out"]}]
    results, todo = {}, []
    for i, sh in enumerate(shards):
        st = backend.settings({**job.get("settings", {}),
                               **{k: sh[k] for k in ("seed", "coverage_spp") if k in sh}})
        ckey = _cache_key(job, scene, read, backend, st)
        if ckey and (hit := cache.lookup(ckey)):
            results[i] = cache.restore(hit, sh["out"])
        else:
            todo.append((i, sh["out"], st, ckey))
    if todo:
        t0 = time.perf_counter()
        backend.prepare(scene, todo[0][2])
        if read is not scene:
            backend.focus_on(read)
        prepare_ms = (time.perf_counter() - t0) * 1e3
        try:
            for n, (i, out, st, ckey) in enumerate(todo):
                if n:
                    backend.reseed(scene, st)
                frames = _frames(backend, st)
                results[i] = _record(job, scene, st, frames, prepare_ms if n == 0 else 0.0,
                                     ckey)
                _write(out, results[i], frames)
                if ckey:
                    cache.store(ckey, out)
        finally:
            backend.close()
    records = [results[i] for i in range(len(shards))]
    return records if "shards" in job else records[0]


@dataclasses.dataclass
class _Frames:
    times_ms: list
    stages: list           # per timed frame: stage -> ms
    last: object           # the last Frame
    coverage: np.ndarray | None


def _frames(backend, settings) -> _Frames:
    times, stages, frame = [], [], None
    for i in range(settings["warmup"] + settings["frames"]):
        t = time.perf_counter()
        frame = backend.render()            # returns only once the image is read back
        dt = (time.perf_counter() - t) * 1e3
        if i >= settings["warmup"]:
            times.append(dt)
            stages.append(frame.timings_ms)
    coverage = frame.coverage if frame.coverage is not None else backend.extra_coverage()
    return _Frames(times, stages, frame, coverage)


def _record(job, scene, settings, fr: _Frames, prepare_ms, ckey) -> dict:
    """run.json's content: what was rendered, how long it took, on what."""
    frame, img = fr.last, fr.last.image
    ft = summarize(fr.times_ms)
    stage_names = sorted({k for s in fr.stages for k in s})
    result = {
        "status": "ok", "backend": job["backend"], "settings": settings,
        "scene": {"id": scene.id, "name": scene.name, "droplets": scene.count,
                  "resolution": list(scene.camera.resolution), "source": scene.source},
        "frame_ms": ft["median"], "frame_ms_iqr": ft["iqr"], "frame_ms_stats": ft,
        "frames_ms": fr.times_ms, "droplets_per_s": scene.count / (ft["median"] / 1e3),
        "stages_ms": {k: summarize([s.get(k, 0.0) for s in fr.stages])["median"]
                      for k in stage_names},
        "prepare_ms": prepare_ms, "counts": frame.counts, "device": frame.device,
        "frame_extra": frame.extra,
        "finite": bool(np.isfinite(img).all()),
        "peak_rss_mib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
        "machine": fingerprint.machine(), "dropbench": __version__,
        "source": fingerprint.source(),
        "finished": datetime.now(timezone.utc).isoformat(timespec="seconds"),
    }
    if ckey:
        result.update(cache_hit=False, cache_key=ckey)
    return result


def _write(out, result: dict, fr: _Frames) -> None:
    img = fr.last.image.astype(np.float32)
    output.write_npy(f"{out}/image.npy", img)
    output.write_exr(f"{out}/image.exr", img)
    output.write_png(f"{out}/image.png", tonemap(img))
    if fr.coverage is not None:
        output.write_npy(f"{out}/coverage.npy", fr.coverage.astype(np.float32))
    output.write_json(f"{out}/run.json", result)     # last: its presence marks a finished job
