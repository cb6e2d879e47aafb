"""Runs and sweeps. A point = one scene rendered by the chosen backends and by the ground
truth (two seeds, for the noise floor); every backend render runs in its own worker process.
A finished point leaves point.json (written last, atomically), so a sweep resumes by skipping
the points that have one."""
from __future__ import annotations

import hashlib
import itertools
import json
from pathlib import Path

import numpy as np

from backends.base import COMMON, registry
from scenes import InputError
from . import isolate, metrics, output

GT = "mitsuba"
GT_TARGET = 0.98     # droplet-region noise-floor SSIM a reference must reach to count as converged
SCENE_KEYS = ("particles", "seed", "resolution")


def backend_classes(names=None) -> dict:
    reg = registry()
    if names:
        for n in names:
            if n not in reg:
                raise InputError("--backend", f"unknown backend {n!r}; installed: "
                                 f"{', '.join(sorted(reg))}")
    return {n: reg[n].load() for n in (names or sorted(reg)) if n in reg}


def split_settings(pairs: dict, classes: dict) -> dict:
    """'key=v' goes to every backend with that option; 'backend.key=v' to that backend."""
    out = {n: {} for n in classes}
    for k, v in pairs.items():
        target, _, key = k.rpartition(".")
        names = [target] if target else [n for n, c in classes.items()
                                         if key in c.options or key in COMMON]
        if target and target not in classes:
            raise InputError(f"--set {k}", f"backend {target!r} is not in this run "
                             f"({', '.join(classes)})")
        if not names:
            raise InputError(f"--set {k}", f"no backend in this run has a setting {key!r}")
        for n in names:
            out[n][key] = v
    for n, c in classes.items():          # validate now: a typo fails before any render
        c().settings(out[n])
    return out


def _load_image(d: Path, name="image.npy"):
    p = Path(d) / name
    return np.load(p) if p.exists() else None


def evaluate(point_dir: Path, entries: dict, gt_entries: list, floor=None) -> dict:
    """Metrics of every ok entry against the first GT entry on the shared droplet mask; the
    noise floor is `floor` (a converged GT's, between its halves) or GT seed 1 vs seed 0."""
    ok_gt = [g for g in gt_entries if g["status"] == "ok"]
    if not ok_gt:
        return {"noise_floor": None, "mask_pixels": None}
    ref = _load_image(ok_gt[0]["dir"])
    cov = _load_image(ok_gt[0]["dir"], "coverage.npy")
    if cov is None:        # no GT mask: fall back to the first GL coverage
        cov = next((c for e in entries.values() if e["status"] == "ok"
                    and (c := _load_image(e["dir"], "coverage.npy")) is not None), None)
    mask = metrics.droplet_mask(cov) if cov is not None else None
    if floor is None and len(ok_gt) > 1:
        floor = metrics.compare(_load_image(ok_gt[1]["dir"]), ref, mask)
    for e in entries.values():
        if e["status"] == "ok":
            img = _load_image(e["dir"])
            e["metrics"] = metrics.compare(img, ref, mask)
            _, _, smap = metrics.ssim(img, ref, mask)
            output.write_npy(Path(e["dir"]) / "ssim_map.npy", smap.astype(np.float32))
    if mask is not None:
        output.write_npy(Path(point_dir) / "droplet_mask.npy", mask)
    return {"noise_floor": floor, "mask_pixels": int(mask.sum()) if mask is not None else None,
            "error_split": error_split(entries, floor, mask)}


def error_split(entries: dict, floor, mask):
    """1 - droplet SSIM of: gl-tess vs gl-impostor (the tessellation: same shading, exact
    geometry), gl-impostor vs GT (the shading model), GT seed vs seed (the GT's noise)."""
    tess, imp = entries.get("gl-tess"), entries.get("gl-impostor")
    if not (tess and imp and tess["status"] == imp["status"] == "ok"):
        return None
    _, t_vs_i, _ = metrics.ssim(_load_image(tess["dir"]), _load_image(imp["dir"]), mask)
    model = (imp.get("metrics") or {}).get("ssim_droplets")
    noise = (floor or {}).get("ssim_droplets")
    one_minus = lambda x: None if x is None else 1.0 - x    # noqa: E731
    return {"tessellation": one_minus(t_vs_i), "model": one_minus(model),
            "noise": one_minus(noise)}


def run_point(scene_spec: dict, settings: dict, point_dir: Path, gt: dict | None,
              timeout_s: float = 1800, progress=None, client=None) -> dict:
    """scene_spec: scene/particles/seed/resolution; settings: backend -> settings dict;
    gt: None, {'spp': .., 'seeds': [0, 1], ...} (fixed spp, two seeds) or {'target': ..,
    'estimator': .., 'shard_spp': .., 'max_spp': .., 'time_budget_s': .., ...} (converging,
    its shards on the dask `client` if one is given)."""
    point_dir = Path(point_dir)
    done = point_dir / "point.json"
    if done.exists():
        return json.loads(done.read_text())

    def job(backend, st, sub):
        j = {**scene_spec, "backend": backend, "settings": st, "out": str(point_dir / sub)}
        r = isolate.run_isolated(j, timeout_s)
        r["dir"] = str(point_dir / sub)
        if progress:
            progress(backend, r)
        return r

    gt_entries, conv, floor = [], None, None
    if gt is not None and gt.get("target") is not None:
        gt_entries, conv, floor = converging_gt(scene_spec, gt, point_dir, timeout_s, progress,
                                                client)
    elif gt is not None:
        base = {k: v for k, v in gt.items() if k != "seeds"}
        for seed in gt.get("seeds", (0, 1)):
            gt_entries.append(job(GT, {**base, "seed": seed}, f"gt-seed{seed}"))
    entries = {name: job(name, st, name) for name, st in settings.items() if name != GT}
    point = {"scene": scene_spec, "settings": settings, "gt": gt, "gt_entries": gt_entries,
             "entries": entries}
    point.update(evaluate(point_dir, entries, gt_entries, floor))
    point["gt_status"] = gt_status(gt, conv, point["noise_floor"]) if gt is not None else None
    output.write_json(done, point)
    return point


def converging_gt(scene_spec, gt: dict, point_dir: Path, timeout_s, progress=None,
                  client=None):
    """The GT as shards until its noise floor reaches gt['target'] (harness.converge); the
    estimate (mean or median-of-means) is written as an ordinary GT entry, 'gt'. Returns
    ([entry], the convergence record, the floor between the shards' halves)."""
    from . import converge
    keys = ("target", "estimator", "shard_spp", "max_spp", "time_budget_s", "resources")
    mi = {k: v for k, v in gt.items() if k not in keys}
    r = converge.converge(scene_spec, mi, Path(point_dir) / "gt-shards", gt["target"],
                          gt.get("shard_spp", 16), gt.get("max_spp", 4096),
                          gt.get("time_budget_s", 3600.0), gt.get("estimator", "mean"),
                          client=client, timeout_s=timeout_s, resources=gt.get("resources"))
    d = Path(point_dir) / "gt"
    est = r["mean"] if r["estimator"] == "mean" else r["median_of_means"]
    output.write_npy(d / "image.npy", est.astype(np.float32))
    output.write_npy(d / "variance.npy", r["variance"].astype(np.float32))
    output.write_png(d / "image.png", metrics.tonemap(est))
    first = json.loads((Path(r["dirs"][0]) / "run.json").read_text())
    if (Path(r["dirs"][0]) / "coverage.npy").exists():
        output.write_npy(d / "coverage.npy", np.load(Path(r["dirs"][0]) / "coverage.npy"))
    entry = {"status": "ok", "backend": GT, "dir": str(d), "device": first.get("device"),
             "settings": {**first["settings"], "spp": r["spp"], "seed": None},
             "shards": r["shards"], "shard_dirs": r["dirs"]}
    if progress:
        progress(GT, {**entry, "frame_ms": r["seconds"] * 1e3})
    conv = {k: r[k] for k in ("converged", "target", "estimator", "spp", "shards", "seconds",
                              "history", "standard_error")}
    floor = {k: r["floor"][k] for k in ("ssim", "ssim_droplets")} if r["floor"] else None
    return [entry], conv, floor


def gt_status(gt: dict, conv: dict | None, floor: dict | None) -> dict:
    """Did the reference converge? A fixed-spp GT counts as converged when its seed-vs-seed
    floor reaches GT_TARGET."""
    f = (floor or {}).get("ssim_droplets")
    if f is None:
        f = (floor or {}).get("ssim")
    if conv is not None:
        return {"mode": "converge", **{k: v for k, v in conv.items() if k != "history"},
                "floor_droplets": f}
    return {"mode": "fixed", "spp": gt.get("spp"), "target": GT_TARGET, "estimator": "mean",
            "floor_droplets": f, "converged": f is not None and f >= GT_TARGET}


def run_points(plan, sweep_dir: Path, gt, timeout_s, client=None, done=None,
               resources=None) -> list[dict]:
    """plan: (values, scene_spec, settings) per point. Points run one after another here, or
    as tasks on a dask `client` (a lost worker's point is retried; a finished point is
    skipped by its point.json either way). Returns the points in plan order."""
    dirs = [Path(sweep_dir) / "points" / point_id(v) for v, _, _ in plan]
    if client is None:
        points = []
        for (values, spec, settings), pdir in zip(plan, dirs):
            points.append(run_point(spec, settings, pdir, gt, timeout_s))
            if done:
                done(point_id(values))
    else:
        from distributed import as_completed
        from .converge import workers
        workers(client, resources)                   # a cluster that cannot run them: say so
        futs = {client.submit(run_point, spec, settings, str(pdir.resolve()), gt, timeout_s,
                              retries=2, pure=False, resources=resources): point_id(values)
                for (values, spec, settings), pdir in zip(plan, dirs)}
        for f in as_completed(futs):
            if done:
                done(futs[f])
        points = [f.result() for f in futs]
    for (values, _, _), p in zip(plan, points):
        p["values"] = values
    return points


# --- sweeps ----------------------------------------------------------------------------------

def _value(key, text):
    text = text.strip()
    if key == "resolution":
        from scenes.io import parse_resolution
        return list(parse_resolution(text))
    try:
        x = float(text)
        return int(x) if x == int(x) and ("e" in text.lower() or "." not in text) else x
    except ValueError:
        return text


def parse_grid(specs) -> dict:
    grid = {}
    for spec in specs or []:
        key, sep, vals = spec.partition("=")
        key = key.strip()
        if not sep or not key or not vals.strip():
            raise InputError("--grid", f"expected key=v1,v2,...; got {spec!r}")
        if key in grid:
            raise InputError("--grid", f"{key!r} given twice")
        grid[key] = [_value(key, v) for v in vals.split(",") if v.strip()]
    return grid


def point_id(values: dict) -> str:
    parts = []
    for k, v in sorted(values.items()):
        v = "x".join(map(str, v)) if isinstance(v, list) else str(v)
        parts.append(f"{k.replace('.', '-')}={v}")
    return "_".join(parts) or "default"


def sweep_points(grid: dict):
    keys = list(grid)
    for combo in itertools.product(*(grid[k] for k in keys)):
        yield dict(zip(keys, combo))


def sweep_name(scene: str, grid: dict, backends, sets: dict) -> str:
    blob = json.dumps([scene, grid, sorted(backends), sorted(sets.items())], default=str)
    return f"sweep-{scene.replace(':', '_').replace('/', '_')}-" \
           f"{hashlib.sha1(blob.encode()).hexdigest()[:8]}"
