"""A ground truth that converges. A GT render is S independent shards (k spp each, seeds
base, base+1, ...), each an ordinary cached mitsuba render, so more samples can be added
later without redoing the old ones and whichever worker made a shard, it lands in the same
cache. Shards combine into the mean, a per-pixel variance of that mean (from the shard
spread), and a median-of-means (biased but consistent; robust to fireflies, labelled as
such). Rendering stops when the noise floor -- droplet-region SSIM between the estimates of
the even and the odd shards -- reaches the target, or the sample or time budget runs out.

Shards run as tasks on dask.distributed: a LocalCluster sized to the machine by default, or
an existing scheduler; a lost worker's shard is retried (each task runs the render in its own
worker process, harness.jobs.isolate). Workers pick their Mitsuba variant themselves ('auto':
cuda_ad_rgb where a GPU is)."""
from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np

from backends.base import reference_name
from harness.jobs import isolate
from harness.score import metrics

SHARD_TIMEOUT_S = 3600    # one batch of shards that takes longer counts as failed
# the converging GT's defaults (the CLI's --target / --gt-target ... read them from here)
DEFAULTS = {"target": 0.98, "shard_spp": 16, "max_spp": 4096, "time_budget_s": 3600.0,
            "estimator": "mean"}
ABLATION_MAX_SPP = 4096  # the error split's reference GTs: the GT's spp, at most this
DEMO_ABLATION_SPP = 256  # ... in the demo (3 minutes on 2 cores)


def shard_job(scene_spec: dict, gt: dict, seed: int, spp: int, out_root: Path,
              coverage: bool = False) -> dict:
    settings = {**{k: v for k, v in gt.items() if k not in ("seeds",)}, "spp": spp,
                "seed": seed}
    if not coverage:
        settings["coverage_spp"] = 0          # one shard renders the droplet mask
    return {**scene_spec, "backend": reference_name(), "settings": settings,
            "out": str(Path(out_root) / f"shard-{seed}")}


def batch(jobs: list[dict], n: int) -> list[dict]:
    """Merge single-seed shard jobs into at most n jobs, each of which prepares the scene once
    and renders its seeds in turn (harness.jobs.render.run): the per-process start, scene load
    and kernel compilation are paid once per batch, not once per shard."""
    out = []
    for g in (jobs[i::n] for i in range(max(1, n))):
        if not g:
            continue
        common = {k: v for k, v in g[0]["settings"].items() if k not in ("seed", "coverage_spp")}
        shards = [{"out": j["out"], **{k: j["settings"][k] for k in ("seed", "coverage_spp")
                                       if k in j["settings"]}} for j in g]
        out.append({**{k: v for k, v in g[0].items() if k not in ("out", "settings")},
                    "settings": common, "shards": shards})
    return out


def _run(job, timeout_s) -> list[str]:
    """Run one shard job or one batch of them in a worker process; their folders."""
    n = len(job.get("shards", [job]))
    r = isolate.run_isolated(job, timeout_s * n)
    if isinstance(r, dict) and r.get("status") != "ok":
        raise RuntimeError(f"shard job failed: {r.get('reason')}")
    return [sh["out"] for sh in job["shards"]] if "shards" in job else [job["out"]]


def workers(client, resources: dict | None = None) -> int:
    """How many of the cluster's workers can take a task that asks for `resources` (dask
    worker resources, e.g. {'GPU': 1} for workers started with --resources GPU=1)."""
    if client is None:
        return 1
    ws = client.scheduler_info().get("workers", {}).values()
    n = sum(all(w.get("resources", {}).get(k, 0) >= v for k, v in (resources or {}).items())
            for w in ws)
    if resources and not n:
        from scenes import InputError
        want = ",".join(f"{k}={v:g}" for k, v in resources.items())
        raise InputError("--task-resources", f"no worker of the cluster offers {want}; start "
                         f"workers with `dask worker SCHEDULER --resources \"{want}\"`")
    return max(1, n)


def run_shards(jobs, client=None, timeout_s=SHARD_TIMEOUT_S, progress=None,
               resources: dict | None = None) -> list[str]:
    """Run shard jobs here (one batch) or as dask tasks (a batch per worker that offers
    `resources`; a lost worker's batch is retried, its finished shards come back from the
    cache); returns their folders, in the order of `jobs`."""
    batches = batch(jobs, workers(client, resources))
    done = 0
    if client is None:
        for b in batches:
            done += len(_run(b, timeout_s))
            if progress:
                progress(done, len(jobs))
    else:
        from distributed import as_completed
        futs = [client.submit(_run, b, timeout_s, retries=3, pure=False, resources=resources)
                for b in batches]
        for f in as_completed(futs):
            done += len(f.result())
            if progress:
                progress(done, len(jobs))
    return [j["out"] for j in jobs]


def load(dirs) -> np.ndarray:
    return np.stack([np.load(Path(d) / "image.npy").astype(np.float64) for d in dirs])


def mean_and_variance(shards: np.ndarray):
    """Mean image and the per-pixel variance of that mean (shard spread / S)."""
    s = len(shards)
    m = shards.mean(axis=0)
    v = shards.var(axis=0, ddof=1) / s if s > 1 else np.full_like(m, np.inf)
    return m, v


def median_of_means(shards: np.ndarray, groups: int | None = None) -> np.ndarray:
    """Split the shards into `groups` groups (default ~sqrt S, at least 3), average each,
    take the per-pixel median: a firefly in one shard moves one group mean only."""
    s = len(shards)
    g = groups or max(3, int(round(math.sqrt(s))))
    g = min(g, s)
    parts = np.array_split(shards, g)
    return np.median(np.stack([p.mean(axis=0) for p in parts]), axis=0)


def estimate(shards, kind="mean"):
    return mean_and_variance(shards)[0] if kind == "mean" else median_of_means(shards)


def noise_floor(shards: np.ndarray, mask=None, kind="mean") -> dict:
    """The metric between the estimates of two independent halves (even / odd shards)."""
    if len(shards) < (2 if kind == "mean" else 6):     # median-of-means: 3 groups a half
        return {"ssim": None, "ssim_droplets": None}
    a, b = estimate(shards[0::2], kind), estimate(shards[1::2], kind)
    full, region, _ = metrics.ssim(a, b, mask)
    return {"ssim": full, "ssim_droplets": region}


def standard_error(shards, mask):
    """Standard error of the droplet-region mean radiance, relative to that mean."""
    m = shards.mean(axis=0)
    sel = mask if mask is not None and mask.any() else np.ones(m.shape[:2], bool)
    per_shard = shards[:, sel].mean(axis=(1, 2))
    return float(per_shard.std(ddof=1) / math.sqrt(len(shards)) / max(m[sel].mean(), 1e-30))


def z_test(m1, v1, m2, v2, alpha=0.01, dof=None) -> dict:
    """Do two GT renders agree statistically? Per-pixel z = (m1 - m2) / sqrt(v1 + v2) on
    every channel, against a Sidak-corrected two-sided threshold for all the tests. With
    variances estimated from S shards pass dof = S - 1: the statistic is then Student-t
    (heavy tailed at few shards), not normal."""
    from scipy.stats import norm, t as student
    var = v1 + v2
    ok = var > 0
    z = np.zeros_like(m1)
    z[ok] = (m1[ok] - m2[ok]) / np.sqrt(var[ok])
    n = int(ok.sum())
    a_each = 1 - (1 - alpha) ** (1 / max(n, 1))
    z_crit = float(norm.isf(a_each / 2) if dof is None else student.isf(a_each / 2, dof))
    worst = float(np.abs(z).max()) if n else 0.0
    return {"passed": worst <= z_crit, "z_max": worst, "z_crit": z_crit, "tests": n,
            "failed_pixels": int((np.abs(z) > z_crit).any(axis=-1).sum())}


GROWTH_MARGIN = 1.15   # a round's samples over what the 1/N law predicts (noise of the floor)


def next_round(have: int, floor: float | None, target: float) -> int:
    """Shards to add after `have` shards whose half-against-half floor is `floor`: the floor's
    defect 1 - floor falls as 1/samples once the noise is small (tire spray 10^4 with the sun:
    0.039 / 0.020 / 0.011 at 256 / 512 / 1024 spp), so about have * (D / D_target - 1) more,
    with a margin, an even total (equal halves), and never more than doubling: a floor that
    misses the target by a little costs a little, not as much again."""
    if floor is None or not 0 < floor < 1:
        return have
    need = have * (1 - floor) / (1 - target) * GROWTH_MARGIN - have
    add = max(1, math.ceil(need))
    add += (have + add) % 2
    return min(add, have)


def converge(scene_spec, gt: dict, out_root: Path, target=DEFAULTS["target"],
             shard_spp=DEFAULTS["shard_spp"], max_spp=DEFAULTS["max_spp"],
             time_budget_s=DEFAULTS["time_budget_s"], estimator=DEFAULTS["estimator"],
             client=None, first_round=None, progress=None, timeout_s=SHARD_TIMEOUT_S,
             base_seed=1000, resources=None):
    """Add shards in rounds until the droplet-region noise floor of `estimator` reaches
    `target`, or max_spp / time_budget_s runs out. A round adds what the floor predicts it
    needs (next_round), and is cut to what the time left allows at the rate measured so far,
    so the budget holds."""
    t0 = time.perf_counter()
    dirs, mask, cov, history = [], None, None, []
    n_next = first_round or 4         # shards in the first round
    reached = False
    while True:
        have = len(dirs)
        want = min(n_next, max_spp // shard_spp - have)
        if have:
            elapsed = time.perf_counter() - t0
            want = min(want, int((time_budget_s - elapsed) * have / elapsed))
        if want <= 0:
            break
        # the request's own seed moves every shard's: a second GT of other noise (gt-set seed=)
        jobs = [shard_job(scene_spec, gt, base_seed + int(gt.get("seed", 0)) + have + i,
                          shard_spp, out_root,
                          coverage=have + i == 0) for i in range(want)]
        dirs += run_shards(jobs, client, timeout_s, resources=resources)
        if mask is None:
            f = Path(dirs[0]) / "coverage.npy"
            cov = np.load(f) if f.exists() else None
            mask = metrics.droplet_mask(cov) if cov is not None else None
        shards = load(dirs)
        fl = noise_floor(shards, mask, estimator)
        other = "mom" if estimator == "mean" else "mean"       # both, for comparing them
        history.append({"spp": len(dirs) * shard_spp, "seconds": time.perf_counter() - t0,
                        **fl, f"ssim_droplets_{estimator}": fl["ssim_droplets"],
                        f"ssim_droplets_{other}": noise_floor(shards, mask, other)
                        ["ssim_droplets"]})
        if progress:
            progress(history[-1])
        f = fl["ssim_droplets"] if fl["ssim_droplets"] is not None else fl["ssim"]
        if f is not None and f >= target:
            reached = True
            break
        if time.perf_counter() - t0 > time_budget_s:
            break
        n_next = next_round(len(dirs), f, target)
    shards = load(dirs)
    m, v = mean_and_variance(shards)
    return {"converged": reached, "target": target, "estimator": estimator,
            "spp": len(dirs) * shard_spp, "shards": len(dirs), "shard_spp": shard_spp,
            "seconds": time.perf_counter() - t0, "history": history,
            "floor": history[-1] if history else None, "mean": m, "variance": v,
            "median_of_means": median_of_means(shards) if len(shards) >= 3 else None,
            "standard_error": standard_error(shards, mask) if len(shards) > 1 else None,
            "mask": mask, "coverage": cov, "dirs": dirs}


def local_client(workers: int | None = None, scheduler: str | None = None):
    """A dask client: an existing scheduler, or a LocalCluster of `workers` single-threaded
    workers (default: one per core) that the client owns, so closing it stops them. Each
    task renders in its own process, and Dr.Jit's LLVM backend uses every core there: on a
    CPU-only machine a second local worker buys nothing (measured: README)."""
    import os
    from distributed import Client
    if scheduler:
        return Client(scheduler)
    return Client(n_workers=workers or os.cpu_count() or 1, threads_per_worker=1,
                  processes=True, dashboard_address=None)
