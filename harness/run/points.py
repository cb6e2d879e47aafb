"""Points: a frozen scene and each backend's settings in; point.json out. A point = the scene
rendered by the chosen backends (each in its own worker process), by the reference (harness.gt)
and as its references (one worker per backend), scored (evaluate). point.json is written last,
atomically, so a sweep resumes by skipping the points that have one."""
from __future__ import annotations

import hashlib
import json
import os
import shutil
import sys
from pathlib import Path

from backends.base import reference_name
from scenes import InputError, io as scene_io
from harness.gt import reference as gtref
from harness.gt.converge import ABLATION_MAX_SPP
from harness.gt.reference import CONVERGE_KEYS
from harness.jobs import isolate, output
from harness.run import evaluate
from harness.run.sweeps import ablation_key, point_id


NULL_MAX_SPP = 64        # no droplets: only texture edges are noisy (but a spp costs as much)


def config_id(scene_id: str, settings: dict, gt: dict | None,
              ablation: int = ABLATION_MAX_SPP) -> str:
    """What a point's results depend on (beyond the code): the scene, each backend's
    effective settings, the ground-truth request. Two runs of one folder must agree on it."""
    blob = json.dumps({"scene": scene_id, "settings": settings, "gt": gt,
                       **ablation_key(ablation, gt)}, sort_keys=True, default=str)
    return hashlib.sha256(blob.encode()).hexdigest()[:16]


def read_point(point_dir: Path) -> dict | None:
    """point.json, or None when absent or unreadable (a damaged record is redone)."""
    f = Path(point_dir) / "point.json"
    try:
        return json.loads(f.read_text())
    except FileNotFoundError:
        return None
    except (OSError, ValueError) as e:
        print(f"warning: {f} is unreadable ({e}); the point is run again", file=sys.stderr)
        return None


def claim(point_dir: Path, scene, config: str, field: str = "--name") -> dict | None:
    """Make point_dir this point's folder: new, or holding the same point (resumed: its record
    is returned). A folder that holds another point is refused, not overwritten."""
    point_dir = Path(point_dir)
    old = read_point(point_dir)
    taken = old is not None and old.get("config") != config
    frozen = point_dir / scene_io.FROZEN
    if old is None and frozen.exists():
        try:
            taken = scene_io.load(frozen).id != scene.id
        except InputError:
            taken = False                     # a half-written scene of an interrupted run
    if taken:
        raise InputError(field, f"{point_dir} holds results of other arguments (scene, "
                         "settings or ground truth); choose another name or remove it")
    scene_io.freeze(scene, point_dir)
    return old


def scene_ref(point_dir: Path, scene) -> dict:
    """How a job names its scene: the frozen copy in the point folder and its id."""
    return {"scene": str((Path(point_dir) / scene_io.FROZEN).resolve()), "scene_id": scene.id}


HI_SUPERSAMPLE = 8       # the error split's "correct coverage" GL render (gl-impostor)

def reference_jobs(gt: dict, conv: dict | None, settings: dict, ablation: int) -> dict:
    """The extra renders a point is scored with: the null image (no droplets), and for the
    error split (ablation: their spp cap, 0 = none; none where the split does not apply) the
    two ablation GTs and gl-impostor at high supersampling (with and without its shading
    level of detail).
    name -> (backend, settings, folder, extra job keys). They use seed 0 like the reference
    (common random numbers: where a scene part is the same, so is its noise)."""
    base = {k: v for k, v in gt.items() if k not in (*CONVERGE_KEYS, "seeds")}
    spp = conv["spp"] if conv is not None else gt["spp"]
    jobs = {"null": (reference_name(), {**base, "spp": min(spp, NULL_MAX_SPP), "seed": 0,
                          "coverage_spp": 0}, "gt-null", {"droplets": "none"})}
    if ablation and not evaluate.split_blockers(settings.get("gl-impostor", {})):
        for ab in ("envonly", "isolated"):
            jobs[ab] = (reference_name(), {**base, "spp": min(spp, ablation), "seed": 0,
                             "coverage_spp": 0, "ablation": ab}, f"gt-{ab}", {})
        if "gl-impostor" in settings:
            hi = {**settings["gl-impostor"], "supersample": HI_SUPERSAMPLE, "warmup": 0,
                  "frames": 1}
            jobs["hi"] = ("gl-impostor", hi, f"gl-impostor-ss{HI_SUPERSAMPLE}", {})
            if float(hi.get("shade_lod_px", 1)) != 0:     # and without the level of detail
                jobs["hi_full"] = ("gl-impostor", {**hi, "shade_lod_px": 0},
                                   f"gl-impostor-ss{HI_SUPERSAMPLE}-lod0", {})
    return jobs


def finished(old: dict | None) -> bool:
    """A point record whose every render succeeded: resuming keeps it as it is."""
    return old is not None and all(e["status"] == "ok" for e in
                                   [*old["entries"].values(), *old.get("gt_entries", []),
                                    *old.get("references", {}).values()])


def _seeds(ref: dict, st: dict, seeds: list, point_dir: Path, timeout_s, progress) -> list:
    """A fixed-spp GT's seeds in one worker (one scene load; each seed its own job folder,
    record and cache entry): the entries in seed order."""
    subs = [f"gt-seed{s}" for s in seeds]
    job = {**ref, "backend": reference_name(), "settings": st,
           "shards": [{"seed": s, "out": str(point_dir / sub)} for s, sub in zip(seeds, subs)]}
    rs = isolate.run_isolated(job, timeout_s)
    rs = rs if isinstance(rs, list) else [dict(rs) for _ in subs]          # the batch failed
    for r, sub in zip(rs, subs):
        r["dir"] = sub
        if progress:
            progress(f"{reference_name()} ({sub})", r)
    return rs


def _kept(e) -> bool:
    return e is not None and e.get("status") == "ok"


def _batch(ref: dict, point_dir: Path, jobs: dict, timeout_s, progress) -> dict:
    """jobs: name -> (backend, settings, folder, extra job keys), one backend: rendered in one
    worker (isolate.run_batch), each reported to progress as it finishes; name -> record."""
    names, out = list(jobs), {}

    def each(i, r):
        backend, _, sub, _ = jobs[names[i]]
        r["dir"] = sub
        if progress:
            progress(f"{backend} ({sub})" if sub != backend else backend, r)
        out[names[i]] = r
    isolate.run_batch([{**ref, "backend": b, "settings": st, "out": str(point_dir / sub), **x}
                       for b, st, sub, x in jobs.values()], timeout_s, each)
    return out


def run_point(ref: dict, settings: dict, point_dir: Path, gt: dict | None,
              timeout_s: float = isolate.TIMEOUT_S, progress=None, client=None, config=None,
              old: dict | None = None, ablation: int = ABLATION_MAX_SPP, borrowed=()) -> dict:
    """ref: the frozen scene (scene_ref); settings: backend -> settings dict;
    gt: None, {'spp': .., 'seeds': [0, 1], ...} (fixed spp, two seeds) or {'target': ..,
    'estimator': .., 'shard_spp': .., 'max_spp': .., 'time_budget_s': .., ...} (converging,
    its shards on the dask `client` if one is given). With a GT the point also renders the
    null image and (ablation) the error split's references. `old`: this point's earlier
    record (claim): its ok entries are kept, its failed ones rendered again. `borrowed`:
    backends another point of the sweep renders with the same scene and settings (attach
    adds them here afterwards)."""
    point_dir = Path(point_dir)
    if finished(old):
        return old
    old = old or {}
    gt_entries, conv, floor = [], None, None
    if old.get("gt_entries") and all(_kept(g) for g in old["gt_entries"]):
        gt_entries, conv = old["gt_entries"], old.get("gt_convergence")
        floor = old.get("noise_floor") if conv is not None else None
    elif gt is not None and gt.get("target") is not None:
        gt_entries, conv, floor = gtref.converging_gt(ref, gt, point_dir, timeout_s, progress,
                                                client)
    elif gt is not None:
        base = {k: v for k, v in gt.items() if k != "seeds"}
        gt_entries = _seeds(ref, base, list(gt.get("seeds", (0, 1))), point_dir, timeout_s,
                            progress)
    todo = {name: (name, st, name, {}) for name, st in settings.items()
            if name != reference_name() and name not in borrowed}
    # each in a worker of its own, unlike the references: their timings are the product
    entries = {n: old["entries"][n] if _kept(old.get("entries", {}).get(n))
               else _batch(ref, point_dir, {n: todo[n]}, timeout_s, progress)[n] for n in todo}
    refs = {}
    if gt is not None and any(_kept(g) for g in gt_entries):
        wanted = reference_jobs(gt, conv, settings, ablation)
        got = {n: old["references"][n] for n in wanted
               if _kept(old.get("references", {}).get(n))}
        for backend in dict.fromkeys(b for b, *_ in wanted.values()):   # one worker each
            got.update(_batch(ref, point_dir, {n: j for n, j in wanted.items()
                                               if j[0] == backend and n not in got},
                              timeout_s, progress))
        refs = {n: got[n] for n in wanted}
    point = {"scene": {"file": scene_io.FROZEN, "id": ref["scene_id"]}, "config": config,
             "settings": settings, "gt": gt, "gt_entries": gt_entries, "gt_convergence": conv,
             "entries": entries, "references": refs}
    return _score_and_write(point_dir, point, floor)


def _score_and_write(point_dir: Path, point: dict, halves=None) -> dict:
    point.update(evaluate.evaluate(point_dir, point["entries"], point["gt_entries"],
                                   point["references"], point["gt_convergence"], halves))
    if point["gt"] is not None:
        point["gt_status"] = gtref.gt_status(point["gt"], point["gt_convergence"],
                                             point["noise_floor"], point["gt_entries"])
    else:
        point["gt_status"] = None
    output.write_json(Path(point_dir) / "point.json", point)
    return point


def shared_renders(plan_settings) -> list[dict]:
    """plan_settings: per point (scene id, {backend: effective settings}). For each point, the
    backends an earlier point renders identically (same scene, same effective settings: a
    grid key the backend has no option for changes nothing): backend -> that point's index."""
    first, out = {}, []
    for i, (scene_id, eff) in enumerate(plan_settings):
        mine = {}
        for name, st in eff.items():
            key = (name, scene_id, json.dumps(st, sort_keys=True, default=str))
            if key in first:
                mine[name] = first[key]
            else:
                first[key] = i
        out.append(mine)
    return out


def attach(point_dir: Path, point: dict, name: str, src_dir: Path, src_entry: dict,
           src_id: str) -> None:
    """Give a point another point's render of `name` (linked, not copied: same files)."""
    if src_entry["status"] != "ok":
        point["entries"][name] = {**src_entry, "shared_from": src_id}
        return
    dst = Path(point_dir) / name
    if dst.exists():
        shutil.rmtree(dst)
    shutil.copytree(Path(src_dir) / src_entry["dir"], dst, copy_function=_link_or_copy,
                    ignore=shutil.ignore_patterns("*_map.npy"))
    point["entries"][name] = {**{k: v for k, v in src_entry.items() if k != "metrics"},
                              "dir": name, "shared_from": src_id}


def _link_or_copy(src, dst):
    try:
        os.link(src, dst)
    except OSError:
        shutil.copy2(src, dst)

def run_points(plan, sweep_dir: Path, gt, timeout_s, client=None, done=None,
               resources=None, ablation=ABLATION_MAX_SPP) -> list[dict]:
    """plan: (values, point_dir, scene ref, settings, config, old record, shared) per point
    (claim; shared: shared_renders). Points run one after another here, or as tasks on a
    dask `client` (a lost worker's point is retried; a finished point is kept by its
    point.json either way); then each shared render is attached to the points that share it
    and those are scored again. Returns the points in plan order, each with its folder
    relative to sweep_dir."""
    if client is None:
        points = []
        for values, pdir, ref, settings, cfg, old, shared in plan:
            points.append(run_point(ref, settings, pdir, gt, timeout_s, config=cfg, old=old,
                                    ablation=ablation, borrowed=set(shared)))
            if done:
                done(point_id(values))
    else:
        from distributed import as_completed
        from harness.gt.converge import workers
        workers(client, resources)                   # a cluster that cannot run them: say so
        futs = {client.submit(run_point, ref, settings, str(Path(pdir).resolve()), gt,
                              timeout_s, config=cfg, old=old, ablation=ablation,
                              borrowed=set(shared), retries=2, pure=False,
                              resources=resources): point_id(values)
                for values, pdir, ref, settings, cfg, old, shared in plan}
        for f in as_completed(futs):
            if done:
                done(futs[f])
        points = [f.result() for f in futs]
    for (values, pdir, _, _, _, _, shared), p in zip(plan, points):
        todo = {n: i for n, i in shared.items()
                if p["entries"].get(n, {}).get("shared_from") != point_id(plan[i][0])
                or p["entries"][n]["status"] != points[i]["entries"].get(n, {}).get("status")}
        for name, i in todo.items():
            src = points[i]["entries"].get(name)
            if src is not None:
                attach(pdir, p, name, plan[i][1], src, point_id(plan[i][0]))
        if todo:
            _score_and_write(pdir, p, p.get("noise_floor") if p.get("gt_convergence")
                             else None)
    for (values, pdir, *_), p in zip(plan, points):
        p["values"] = values
        p["dir"] = str(Path(pdir).resolve().relative_to(Path(sweep_dir).resolve()))
    return points
