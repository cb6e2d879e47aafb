"""dropbench command line. Bad input prints one line naming the field and exits 2."""
from __future__ import annotations

import argparse
import math
import signal
import sys
from contextlib import contextmanager
from pathlib import Path

import numpy as np

from scenes import InputError
from harness.gt import floor as floormod
from harness.jobs import output
from harness.gt.converge import ABLATION_MAX_SPP, DEMO_ABLATION_SPP, DEFAULTS as CONVERGE
from harness.jobs.isolate import TIMEOUT_S

RESULTS = Path("results")


class Help(argparse.RawDescriptionHelpFormatter):
    """--help shows each option's default (where it has one) and keeps the examples' lines."""

    def _get_help_string(self, action):
        h = action.help or ""
        if action.default not in (None, False, argparse.SUPPRESS) and "%(default)" not in h \
                and (action.option_strings or action.nargs in ("?", "*")):
            h += " (default: %(default)s)"
        return h


class Parser(argparse.ArgumentParser):
    """argparse with the house error format (one line, exit status 2) and --help with
    defaults and an example."""

    def __init__(self, *args, **kw):
        kw.setdefault("formatter_class", Help)
        super().__init__(*args, **kw)

    def error(self, message):
        print(f"error: {self.prog}: {message} (see --help)", file=sys.stderr)
        sys.exit(2)


def _number(kind, lo=-math.inf, hi=math.inf, lo_open=False, what=None):
    """An argparse type: a finite int/float in [lo, hi] (or (lo, hi])."""
    def parse(text):
        try:
            x = float(text)
            if not math.isfinite(x):
                raise ValueError
            if kind is int:
                if x != int(x):
                    raise ValueError
                x = int(x)
        except (ValueError, OverflowError):
            want = "an integer" if kind is int else "a number"
            raise argparse.ArgumentTypeError(f"expected {want}, got {text!r}") from None
        if x < lo or x > hi or (lo_open and x == lo):
            rng = what or f"{'(' if lo_open else '['}{lo:g}, {hi:g}]"
            raise argparse.ArgumentTypeError(f"must be {rng}, got {text}")
        return x
    return parse


POSITIVE_INT = _number(int, 1, 2**31 - 1, what="a positive integer")
SEED = _number(int, 0, 2**63 - 1, what="a non-negative integer")
SECONDS = _number(float, 0, 1e9, lo_open=True, what="a positive number of seconds")
FRACTION = _number(float, 0, 1, lo_open=True, what="in (0, 1), e.g. 0.98")


def _scene_args(p, default=None):
    p.add_argument("scene", nargs="?" if default else None, default=default,
                   help="preset name (tire-spray, rain, cloud, vof, hard-cases:CASE) or a "
                   ".toml scene file")
    p.add_argument("--particles", type=POSITIVE_INT, help="droplet count (presets, or a scene "
                   "file's generator)")
    p.add_argument("--seed", type=SEED, help="generator seed (presets, or a scene file's "
                   "generator)")
    p.add_argument("--resolution", help="WIDTHxHEIGHT, e.g. 640x360")


def _scene(a):
    from scenes.io import parse_resolution, scene_from_arg
    res = parse_resolution(a.resolution) if a.resolution else None
    return scene_from_arg(a.scene, a.particles, a.seed, res)


def _settings(pairs) -> dict:
    out = {}
    for kv in pairs or []:
        k, sep, v = kv.partition("=")
        if not sep or not k:
            raise InputError("--set", f"expected key=value, got {kv!r}")
        out[k.strip()] = v.strip()
    return out


def _emit(a, obj, text):
    if a.json:
        print(output.dumps(obj, indent=2))
    elif not a.quiet:
        print(text)


# --- commands --------------------------------------------------------------------------

def cmd_doctor(a):
    from harness import doctor
    rep = doctor.collect()
    _emit(a, rep, doctor.format_report(rep))
    return 1 if doctor.problems(rep) else 0


def cmd_scene_new(a):
    from scenes import io
    scene = _scene(a)
    toml, npz = io.save(scene, a.out)
    _emit(a, {"toml": str(toml), "npz": str(npz), "scene": scene.id},
          f"wrote {toml} and {npz} ({scene.count} droplets, id {scene.id})")
    return 0


def cmd_render(a):
    from harness.jobs.probe import probe_backends
    from harness.run import folders
    from harness.jobs import render
    from backends.base import load_backend
    from scenes.io import freeze
    cls = load_backend(a.backend)
    scene = _scene(a)
    settings = _settings(a.set)
    cls().settings(settings)                 # validate before any work
    out = Path(a.out)
    folders.writable(out, "--out")
    ok, why = probe_backends([a.backend])[a.backend]
    if not ok:
        print(f"error: backend {a.backend} is not available here: {why}", file=sys.stderr)
        return 3
    job = {"scene": str(freeze(scene, out).resolve()), "scene_id": scene.id,
           "backend": a.backend, "settings": settings, "out": str(out)}
    r = render.run(job)
    if r.get("cache_hit"):
        text = f"{a.backend}: {r['scene']['id']}  GT cache hit ({r['cached_from']}) -> {a.out}/"
    else:
        text = (f"{a.backend}: {r['scene']['id']}  frame {r['frame_ms']:.1f} ms (IQR "
                f"{r['frame_ms_iqr']:.1f}), {r['droplets_per_s']:.3g} droplets/s -> {a.out}/")
    _emit(a, r, text)
    return 0


def _gt_settings(a):
    """The ground-truth request, every value checked now (not after the renders)."""
    if a.no_gt:
        return None
    from backends.base import load_backend, reference_name
    extra = _settings(a.gt_set)
    load_backend(reference_name())().settings({"spp": a.gt_spp, **extra})
    if a.gt_target is not None:
        for k in ("spp", "seed"):
            if k in extra:
                raise InputError(f"--gt-set {k}", "shards set their own spp and seeds: use "
                                 "--gt-spp (per shard) and --gt-max-spp")
        if a.gt_max_spp < a.gt_spp:
            raise InputError("--gt-max-spp", f"must be at least --gt-spp ({a.gt_spp}), got "
                             f"{a.gt_max_spp}")
        return {"target": a.gt_target, "estimator": a.gt_estimator, "shard_spp": a.gt_spp,
                "max_spp": a.gt_max_spp, "time_budget_s": a.gt_time_budget,
                **({"resources": _resources(a)} if _resources(a) else {}), **extra}
    return {"spp": a.gt_spp, "seeds": [0, 1], **extra}


def _resources(a) -> dict | None:
    """--task-resources GPU=1,MEM=2 -> {'GPU': 1.0, 'MEM': 2.0}: dask worker resources each
    task asks for, so shards run only on workers started with them."""
    text = getattr(a, "task_resources", None)
    if not text:
        return None
    out = {}
    for kv in text.split(","):
        k, sep, v = kv.partition("=")
        try:
            out[k.strip()] = float(v)
        except ValueError:
            raise InputError("--task-resources", f"expected NAME=AMOUNT[,...], e.g. GPU=1; got "
                             f"{text!r}") from None
        if not sep or not k.strip() or out[k.strip()] <= 0:
            raise InputError("--task-resources", f"expected NAME=AMOUNT[,...], e.g. GPU=1; got "
                             f"{text!r}")
    return out


@contextmanager
def _cluster(a, wanted=True):
    """The dask client of --workers / --scheduler (None without them, or when not wanted),
    closed on the way out."""
    from harness.gt import converge
    client = converge.local_client(a.workers, a.scheduler) \
        if wanted and (a.workers or a.scheduler) else None
    try:
        yield client
    finally:
        if client is not None:
            client.close()


def _say(a, line):
    """progress(item) printing line(item) to stderr, or None under --quiet / --json."""
    if a.quiet or a.json:
        return None
    return lambda *item: print(line(*item), file=sys.stderr)


def _entry_progress(backend, r):
    if r["status"] != "ok":
        text = f"{r['status']}: {r.get('reason', '')}"
    elif r.get("shards"):
        hits = r.get("cached_shards", 0)
        text = (f"{r['shards']} shards, {r['settings']['spp']} spp: "
                + ("all from the cache" if hits == r["shards"] else
                   f"{r['seconds']:.1f} s" + (f" ({hits} from the cache)" if hits else "")))
    elif r.get("cache_hit"):
        text = "cache hit (not a timing)"
    else:
        text = f"{r['frame_ms']:.1f} ms/frame"
    return f"  {backend:12s} {text}"


def _shards_progress(h):
    return (f"  {h['spp']:6d} spp  {h['seconds']:7.1f} s  noise floor SSIM {_num(h['ssim'])} "
            f"frame, {_num(h['ssim_droplets'])} droplets (mean {_num(h['ssim_droplets_mean'])}"
            f", median-of-means {_num(h['ssim_droplets_mom'])})")


def _knobs_progress(row):
    return (f"  sun {row['sun_deg']:5g} deg  roughness {row['roughness']:5g}: floor "
            f"{row['floor_mean']:.3f} mean / {row['floor_mom']:.3f} MoM; GL vs GT SSIM "
            f"{row['gl_ssim_mom']:.3f}, mean radiance {100 * row['gl_mean_rel_diff']:+.1f} %"
            f"  ({row['gt_seconds']:.0f} s)")


def _machine_summary(scene):
    from harness.jobs import fingerprint
    return {"scene": {"id": scene.id, "name": scene.name, "droplets": scene.count,
                      "resolution": list(scene.camera.resolution), "source": scene.source},
            "machine": fingerprint.machine(), "source": fingerprint.source()}


def _run_folder(a, scene) -> Path:
    """--results/--name, or a new folder named after the scene and the time."""
    from harness.run import folders
    results = folders.writable(Path(a.results))
    if a.name:
        return results / folders.check_name(a.name)
    return folders.fresh(results, scene.name)


def cmd_run(a):
    """One scene, the chosen backends (default: every available one) and the ground truth."""
    from harness.jobs import output
    from harness.report import page as report
    from harness.report import results_csv
    from harness.run import points, settings as runset
    scene = _scene(a)
    classes = runset.backend_classes(a.backend)
    gt = _gt_settings(a)
    _resources(a)
    avail, unavailable, gt = _probe(classes, gt)
    settings = runset.split_settings(_settings(a.set), avail)
    config = points.config_id(scene.id, runset.effective_settings(settings, avail), gt,
                              _ablation(a))
    run_dir = _run_folder(a, scene)
    old = points.claim(run_dir, scene, config)
    if not a.quiet and not a.json:
        print(f"run {run_dir}: {scene.id}" + (" (resumed)" if old else ""), file=sys.stderr)
    with _cluster(a, wanted=bool(gt and gt.get("target"))) as client:
        point = points.run_point(points.scene_ref(run_dir, scene), settings, run_dir, gt,
                               a.timeout, _say(a, _entry_progress), client, config=config,
                               old=old, ablation=_ablation(a))
    point["dir"] = "."
    for n, why in unavailable.items():
        point["entries"][n] = {"status": "unavailable", "reason": why, "backend": n}
    summary = {**_machine_summary(scene), "point": point}
    summary = output.write_record(run_dir / "summary.json", summary)
    results_csv.write(run_dir / "results.csv", [summary["point"]])
    path = report.write_run(run_dir, summary)
    lines = _entry_lines(point)
    st = point.get("gt_status")
    if st is not None:
        lines.append(f"GT {st['spp']} spp: " + ("converged" if st["converged"] else
                     "NOT converged") + f" (floor {_num(st['floor_droplets'])}, target "
                     f"{st['target']})")
    _emit(a, {"run": str(run_dir), "report": str(path), "point": point},
          "\n".join(lines + [f"report: {path}"]))
    if not any(e["status"] == "ok" for e in point["entries"].values()):
        print("error: no backend produced an image (the lines above and the report say why)",
              file=sys.stderr)
        return 1
    return 0


def _num(x, spec=".4f"):
    return "n/a" if x is None else format(x, spec)


LOW_HEADROOM = 0.05     # floor - null below this: the normalised score is mostly noise


def _entry_lines(point) -> list[str]:
    """One line per backend: time, the headline droplet score and what it is between."""
    null, floor = point.get("null") or {}, point.get("floor") or {}
    lines = []
    for n, e in point["entries"].items():
        if e["status"] != "ok":
            lines.append(f"{n:12s} {e['status']}: {e.get('reason', '')}")
            continue
        m = e.get("metrics") or {}
        if "ssim_cov" in m:
            err = (m.get("per_droplet") or {}).get("median")
            acc = (f"droplet score {_num(m.get('score'), '.3f')} (SSIM cov "
                   f"{_num(m.get('ssim_cov'))}; null {_num(null.get('ssim_cov'))}, floor "
                   f"{_num(floor.get('ssim_cov'))}; per-droplet error {_num(err, '.3f')})")
            room = (floor.get("ssim_cov") or 0) - (null.get("ssim_cov") or 0)
            if null and floor and room < LOW_HEADROOM:
                acc += f" [low headroom {room:.3f}: the reference barely tells droplets from none]"
            if floor.get("converges") is False:
                acc += f" [{floormod.NOT_CONVERGING}]"
        else:
            acc = "no ground truth"
        lines.append(f"{n:12s} {e['frame_ms']:9.1f} ms/frame  {acc}  {e['device']}")
    return lines


def _probe(classes, gt):
    """Probe the candidates and (with a GT request) the reference at once, in subprocesses:
    (available classes, {name: why not} for the others, the GT request or None)."""
    from backends.base import reference_name
    from harness.jobs.probe import probe_backends
    ref = reference_name()
    probes = probe_backends([*classes, *([ref] if gt is not None else [])])
    if gt is not None and not probes[ref][0]:
        print(f"warning: no ground truth ({probes[ref][1]}); errors are not measured",
              file=sys.stderr)
        gt = None
    avail = {n: c for n, c in classes.items() if probes[n][0]}
    return avail, {n: probes[n][1] for n in classes if n not in avail}, gt


def cmd_sweep(a):
    from tqdm import tqdm
    from scenes.io import scene_from_arg
    from harness.run import folders
    from harness.jobs import output
    from harness.report import page as report
    from harness.report import results_csv
    from harness.run import points, settings as runset, sweeps
    grid = sweeps.parse_grid(a.grid)
    if not grid:
        raise InputError("--grid", "give at least one, e.g. --grid 'lod_px=0.5,1,2'")
    base_sets = _settings(a.set)
    gt = _gt_settings(a)
    resources = _resources(a)
    classes, _, gt = _probe(runset.backend_classes(a.backend), gt)
    if not classes:
        raise InputError("--backend", "no available backend to sweep")
    base_scene = _scene(a)
    results = folders.writable(Path(a.results))
    name = folders.check_name(a.name) if a.name else \
        sweeps.sweep_name(base_scene, grid, classes, base_sets, gt, _ablation(a))
    sweep_dir = results / name
    # every point's scene and settings are built and checked before any is rendered
    scenes = {(a.particles, a.seed, tuple(base_scene.camera.resolution)): base_scene}
    todo = []
    for values in sweeps.sweep_points(grid):
        sv = {k: values.get(k) for k in sweeps.SCENE_KEYS}
        key = (sv["particles"] or a.particles, a.seed if sv["seed"] is None else sv["seed"],
               tuple(sv["resolution"] or base_scene.camera.resolution))
        if key not in scenes:
            scenes[key] = scene_from_arg(a.scene, *key)
        sets = {**base_sets, **{k: v for k, v in values.items() if k not in sweeps.SCENE_KEYS}}
        settings = runset.split_settings(sets, classes)
        scene = scenes[key]
        config = points.config_id(scene.id, runset.effective_settings(settings, classes), gt,
                                  _ablation(a))
        todo.append((values, sweep_dir / "points" / sweeps.point_id(values), scene, settings,
                     config, runset.effective_settings(settings, classes)))
    shared = points.shared_renders([(t[2].id, t[5]) for t in todo])
    plan = [(values, pdir, points.scene_ref(pdir, scene), settings, config,
             points.claim(pdir, scene, config, "--name"), sh)
            for (values, pdir, scene, settings, config, _), sh in zip(todo, shared)]
    del scenes, todo
    if not a.quiet and not a.json:
        print(_sweep_plan_line(plan), file=sys.stderr)
    bar = tqdm(total=len(plan), desc=name, unit="point", disable=a.quiet or a.json)
    with bar, _cluster(a) as client:
        points = points.run_points(plan, sweep_dir, gt, a.timeout, client,
                                 lambda pid: (bar.set_postfix_str(pid), bar.update()),
                                 resources, ablation=_ablation(a))
    summary = {**_machine_summary(base_scene), "grid": grid, "points": points}
    summary = output.write_record(sweep_dir / "sweep.json", summary)
    results_csv.write(sweep_dir / "results.csv", summary["points"])
    path = report.write_sweep(sweep_dir, summary, images=a.images)
    failed = sum(e["status"] != "ok" for p in points for e in p["entries"].values())
    _emit(a, {"sweep": str(sweep_dir), "report": str(path), "points": len(points),
              "failed_entries": failed},
          f"{len(points)} points, {failed} failed entries; report: {path}")
    return 0


def _sweep_plan_line(plan) -> str:
    """What a sweep will do: points done already (resumed), renders shared between points."""
    from harness.run.points import finished
    done = sum(finished(old) for *_, old, _ in plan)
    shared = sum(len(sh) for *_, sh in plan)
    parts = [f"{len(plan)} points"]
    if done:
        parts.append(f"{done} already done (resumed: skipped)")
    if shared:
        parts.append(f"{shared} renders shared with an earlier point (same scene and "
                     "effective settings)")
    return "sweep: " + ", ".join(parts)


def cmd_numerics(a):
    from harness.regress import numerics as nm
    ev = nm.Evaluator()
    try:
        if getattr(a, "numerics_cmd", None) == "solve":
            n, psi = nm.read_cases(a.input)
            rows = nm.solve_cases(ev, n, psi)
            nm.write_cases(a.output, rows)
            _emit(a, {"output": str(a.output), "cases": len(rows), "device": ev.device},
                  f"{len(rows)} cases solved on {ev.device} -> {a.output}")
            return 0
        rows = nm.accuracy_table(ev)
        _emit(a, {"device": ev.device, "rows": rows}, nm.format_table(rows, ev.device))
        return 0
    finally:
        ev.close()


def cmd_bench(a):
    from harness.regress import bench
    try:
        if a.history:
            return _bench_history(a, bench)
        if a.against is not None:
            return _bench_against(a)
        summary, status = bench.bench(a.save_baseline, a.compare, a.threshold, a.alpha,
                                      a.rounds or 9, a.warmup, a.k, a.heavy, Path(a.results),
                                      accept_image=a.accept_image)
    except RuntimeError as e:
        print(f"error: {e}", file=sys.stderr)
        return 3
    text = [f"saved {summary['run']} ({summary['device']['cpu']}; {summary['device']['gl']})"]
    if "rows" in summary:
        cr = summary.get("control_ratio")
        if cr:
            text.append(f"control (fixed CPU work) new/base {cr:.3f}: how much the machine "
                        "itself changed (reported, not divided out)")
        text.append(bench.format_rows(summary["rows"]))
        changed = [r["name"] for r in summary["rows"] if r["image"] == "changed"]
        regress = any(r["verdict"] == "REGRESSION" for r in summary["rows"])
        text.append(("REGRESSION found" if regress else "no regression") + f" (threshold "
                    f"{summary['threshold']:.0%}, Mann-Whitney p < {summary['alpha']})")
        if changed:
            text.append(f"{len(changed)} image(s) changed against the baseline" + (
                ": accepted into the baseline" if a.accept_image else
                " (exit 1; --accept-image takes a deliberate change)"))
    if summary.get("baseline"):
        text.append(f"baseline for this device: {summary['baseline']}")
    _emit(a, summary, "\n".join(text))
    return status


def _bench_against(a):
    from harness.regress import ab
    say = _say(a, lambda i, n: f"  pair {i}/{n} done")
    summary, status = ab.against(a.against or None, a.k, a.pairs, a.rounds or 3, a.warmup,
                                 a.threshold, root=Path(a.results), progress=say)
    text = [f"A = this checkout ({summary['head'][:12]}), B = {summary['against']} "
            f"({summary['commit'][:12]}); {summary['pairs']} interleaved pairs of processes, "
            f"{summary['rounds']} rounds each; A/B = geometric mean of the paired ratios, "
            f"{summary['confidence']:.0%} percentile-bootstrap interval",
            ab.format_rows(summary["rows"]),
            ("REGRESSION or changed image found" if status else "no regression, no changed "
             "image") + f" (regression: the interval above 1 + {summary['threshold']:g})"]
    _emit(a, summary, "\n".join(text))
    return status


def _bench_history(a, bench):
    from harness.regress import history
    dev = Path(a.results) / bench.device_id(bench.device_fingerprint())
    path, found = history.draw(dev, a.threshold)
    text = [f"history of {len(history.load(dev))} runs: {path}"]
    text += [f"  step in {n}: at {', '.join(c)}" for n, c in found.items()] or \
        ["  no lasting step beyond the threshold"]
    _emit(a, {"chart": str(path), "steps": found}, "\n".join(text))
    return 0


def cmd_gt(a):
    """A converging ground truth: shards until the noise floor target or the budget."""
    from backends.base import load_backend
    from scenes.io import freeze
    from harness.gt import converge
    from harness.run import folders
    from harness.jobs import output
    from harness.gt import reference as gtref
    from backends.base import reference_name
    from harness.score.metrics import tonemap
    scene = _scene(a)
    gt = _settings(a.gt_set)
    load_backend(reference_name())().settings({"spp": a.shard_spp, **gt})
    if a.max_spp < a.shard_spp:
        raise InputError("--max-spp", f"must be at least --shard-spp ({a.shard_spp}), got "
                         f"{a.max_spp}")
    resources = _resources(a)
    results = folders.writable(Path(a.results))
    out = results / (folders.check_name(a.name) if a.name else f"gt-{folders.slug(scene.id)}")
    spec = {"scene": str(freeze(scene, out).resolve()), "scene_id": scene.id}
    with _cluster(a) as client:
        r = converge.converge(spec, gt, out / "shards", a.target, a.shard_spp, a.max_spp,
                              a.time_budget, a.estimator, client,
                              progress=_say(a, _shards_progress),
                              resources=resources)
    output.write_npy(out / "mean.npy", r["mean"].astype(np.float32))
    output.write_npy(out / "variance.npy", r["variance"].astype(np.float32))
    output.write_png(out / "mean.png", tonemap(r["mean"]))
    if r["median_of_means"] is not None:
        output.write_npy(out / "median_of_means.npy", r["median_of_means"].astype(np.float32))
        output.write_png(out / "median_of_means.png", tonemap(r["median_of_means"]))
    summary = {k: v for k, v in r.items() if k not in ("mean", "variance", "median_of_means",
                                                       "coverage", "mask")}
    summary.update(scene=scene.id, mom_bias=gtref.mom_bias(r))
    output.write_json(out / "convergence.json", summary)
    state = ("converged" if r["converged"] else
             f"NOT converged (--max-spp {a.max_spp} reached)"
             if r["spp"] + a.shard_spp > a.max_spp else
             f"NOT converged (--time-budget {a.time_budget:g} s ran out)")
    fl = r["floor"] or {}
    floor = (f"droplet-region noise floor {_num(fl['ssim_droplets'])}"
             if fl.get("ssim_droplets") is not None else
             f"no droplet covers a pixel: frame noise floor {_num(fl.get('ssim'))}")
    bias = summary["mom_bias"]
    bias = "" if bias is None else (f"; median-of-means droplet radiance {100 * bias:+.1f} % "
                                    "against the mean")
    _emit(a, summary, f"{state}: {r['spp']} spp in {r['seconds']:.1f} s, {floor} (target "
          f"{a.target}, estimator {a.estimator}{bias}) -> {out}")
    return 0 if r["converged"] else 1


def _floats(flag, text):
    try:
        vals = [float(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise InputError(flag, f"expected comma-separated numbers, got {text!r}") from None
    if not vals or min(vals) <= 0:
        raise InputError(flag, f"expected positive numbers, got {text!r}")
    return vals


def cmd_knobs(a):
    """The GT variance knobs (sun radius x roughness) against the GL-model mismatch."""
    from harness.gt import knobs
    from harness.run import folders
    suns, roughs = _floats("--sun", a.sun), _floats("--roughness", a.roughness)
    scene = _scene(a)
    for r in roughs:          # validate every point before any render
        for sun in suns:
            knobs.knob_scene(scene, sun, r)
    resources = _resources(a)
    results = folders.writable(Path(a.results))
    out = results / (folders.check_name(a.name) if a.name else
                     f"knobs-{folders.slug(scene.id)}")
    with _cluster(a) as client:
        rows = knobs.measure(scene, suns, roughs, out / "points", _say(a, _knobs_progress),
                             resources=resources, shards=a.shards,
                             shard_spp=a.shard_spp, gt=_settings(a.gt_set), client=client)
    knobs.write(rows, out, scene)
    _emit(a, {"rows": rows, "out": str(out)}, f"{len(rows)} points -> {out}/knobs.csv, "
          "knobs.png")
    return 0


def cmd_compare(a):
    from harness.report import compare
    res = compare.compare_paths(a.a, a.b)
    _emit(a, res, compare.format_comparison(res))
    return 0


def cmd_score(a):
    """Any renderer's image against a run's (or sweep point's) ground truth."""
    from harness.run import evaluate
    from harness.score import images
    from harness.report import page as report
    folder = Path(a.run)
    name, doc = report.read_summary(folder, ("summary.json", "point.json"))
    point = doc["point"] if name == "summary.json" else doc
    pdir = folder / point.get("dir", ".") if name == "summary.json" else folder
    img = images.read_linear(a.image, "IMAGE")
    m = evaluate.score_image(pdir, point, img)
    pd = m.get("per_droplet") or {}
    text = (f"{a.image} against {folder}'s ground truth: droplet score "
            f"{_num(m.get('score'), '.3f')} (SSIM cov {_num(m.get('ssim_cov'))}, covered "
            f"{_num(m.get('ssim_covered'))}, FLIP cov {_num(m.get('flip_cov'))}, radiance "
            f"ratio {_num(m.get('radiance_ratio'), '.3f')}, per-droplet error median "
            f"{_num(pd.get('median'), '.3f')} p90 {_num(pd.get('p90'), '.3f')} over "
            f"{pd.get('droplets', 0)} droplets); frame SSIM {_num(m.get('ssim'))}, PSNR "
            f"{_num(m.get('psnr'), '.2f')} dB, FLIP {_num(m.get('flip'))}")
    _emit(a, {"image": str(a.image), "run": str(folder), "metrics": m}, text)
    return 0


def _option_text(name, o) -> str:
    if o.choices:
        rng = " | ".join(map(str, o.choices))
    elif o.kind is str:
        rng = "text"
    else:
        rng = f"{o.kind.__name__} in [{o.lo:g}, {o.hi:g}]"
    return f"  {name:16s} {str(o.default):10s} {rng}\n      {o.help}"


def cmd_settings(a):
    """Each backend's --set options, from their Option declarations."""
    from backends.base import check_names, load_backend, registry
    names = [a.backend] if a.backend else sorted(registry())
    check_names(names)
    out, text = {}, []
    for n in names:
        cls = load_backend(n)
        opts = cls.all_options()
        out[n] = {"role": cls.role, "options": {
            k: {"default": o.default, "type": o.kind.__name__, "choices": list(o.choices),
                "lo": o.lo, "hi": o.hi, "help": o.help} for k, o in opts.items()}}
        text.append(f"{n} ({cls.role})")
        text += [_option_text(k, o) for k, o in sorted(opts.items())]
    _emit(a, out, "\n".join(text))
    return 0


def cmd_report(a):
    from harness.report import page as report
    path = report.rebuild(Path(a.run), a.images, a.single_file)
    _emit(a, {"report": str(path)}, f"report: {path}")
    return 0


# --- the parser: each shared option group declared once, each default in one place ------

def _cluster_args(x, what):
    x.add_argument("--workers", type=POSITIVE_INT, help=f"dask LocalCluster workers: {what}")
    x.add_argument("--scheduler", help="an existing dask scheduler, tcp://HOST:PORT")
    x.add_argument("--task-resources", metavar="NAME=N[,...]", help="dask worker resources "
                   "every task asks for, e.g. GPU=1: only workers started with "
                   "`--resources GPU=1` take them")


def _output_args(x):
    x.add_argument("--results", default=str(RESULTS), help="results folder")
    x.add_argument("--name", help="folder name under --results (default: from the scene)")


def _converge_args(x, prefix, target=CONVERGE["target"]):
    """The converging GT's options: `gt` names them --target ..., `run` --gt-target ...
    (where no target means a fixed-spp GT)."""
    x.add_argument(f"--{prefix}target", type=FRACTION, default=target,
                   help="render the ground truth in shards until its droplet-region noise "
                   f"floor SSIM (two halves of the shards) reaches this, e.g. "
                   f"{CONVERGE['target']}")
    x.add_argument(f"--{prefix}estimator", choices=("mean", "mom"),
                   default=CONVERGE["estimator"],
                   help="plain mean, or median-of-means (biased, firefly-robust)")
    x.add_argument(f"--{prefix}max-spp", type=POSITIVE_INT, default=CONVERGE["max_spp"],
                   help="stop adding shards at this many samples per pixel")
    x.add_argument(f"--{prefix}time-budget", type=SECONDS, default=CONVERGE["time_budget_s"],
                   help="seconds")


def _images_arg(x, default):
    from harness.report.page import IMAGE_MODES
    x.add_argument("--images", choices=IMAGE_MODES, default=default,
                   help="which points' images the report shows (every point, the last one, "
                   "none); the rest are linked to their folders"
                   + ("" if default else "; a run's default: all, a sweep's: last"))


def _gt_set_arg(x):
    x.add_argument("--gt-set", action="append", metavar="KEY=VALUE",
                   help="other ground-truth (reference backend) settings")


def _ablation(a) -> int:
    """The error split's references: their spp cap, 0 for none."""
    return 0 if a.no_ablation else a.ablation_spp


def _run_args(x, gt_target=None, ablation_spp=ABLATION_MAX_SPP):
    _scene_args(x, default="tire-spray")
    x.add_argument("--backend", action="append",
                   help="backend to run (repeatable; default: every available one)")
    x.add_argument("--set", action="append", metavar="[BACKEND.]KEY=VALUE",
                   help="backend setting; unscoped keys go to every backend that has them")
    x.add_argument("--gt-spp", type=POSITIVE_INT, default=64, help="ground-truth samples per "
                   "pixel (with --gt-target: per shard)")
    _converge_args(x, "gt-", target=gt_target)
    _cluster_args(x, "GT shards (run) or whole points (sweep) run on them; concurrent renders "
                  "share the machine, so their timings are not comparable")
    _gt_set_arg(x)
    x.add_argument("--no-gt", action="store_true", help="skip the ground truth")
    x.add_argument("--no-ablation", action="store_true", help="skip the error split's "
                   "references (two ablation GTs and gl-impostor at supersample 8)")
    x.add_argument("--ablation-spp", type=POSITIVE_INT, default=ablation_spp,
                   help="the ablation GTs' samples per pixel: the GT's, at most this")
    _output_args(x)
    x.add_argument("--timeout", type=SECONDS, default=TIMEOUT_S,
                   help="seconds per backend render before it counts as failed")


def _add_scene(sub):
    sc = sub.add_parser("scene", help="scene files")
    scs = sc.add_subparsers(dest="scene_cmd", required=True, parser_class=Parser)
    n = scs.add_parser("new", help="write a scene as FILE.toml + FILE.npz")
    _scene_args(n)
    n.add_argument("--out", required=True, help="FILE.toml")
    n.set_defaults(fn=cmd_scene_new)


def _add_render(sub):
    r = sub.add_parser("render", help="render one scene with one backend")
    _scene_args(r)
    r.add_argument("--backend", required=True, help="a backend name (dropbench settings "
                   "lists them)")
    r.add_argument("--set", action="append", metavar="KEY=VALUE", help="backend setting")
    r.add_argument("--out", required=True, help="output folder")
    r.set_defaults(fn=cmd_render)


def _add_runs(sub):
    for cmd, helptext, target, ablation_spp in (
            ("run", "one scene: the backends, the ground truth, a report", None,
             ABLATION_MAX_SPP),
            ("demo", "the main job: 'run' on the default scene (tire-spray), its ground truth "
             "rendered until it converges", CONVERGE["target"], DEMO_ABLATION_SPP)):
        m = sub.add_parser(cmd, help=helptext)
        _run_args(m, target, ablation_spp)
        m.set_defaults(fn=cmd_run)
    sw = sub.add_parser("sweep", help="the cartesian product of --grid values, resumable")
    _run_args(sw)
    sw.add_argument("--grid", action="append", metavar="KEY=V1,V2,...",
                    help="particles, seed, resolution or a backend setting")
    _images_arg(sw, "last")
    sw.set_defaults(fn=cmd_sweep)


def _add_numerics(sub):
    nu = sub.add_parser("numerics", help="accuracy of the shading library's GLSL solver on "
                        "this GL device against float64")
    nus = nu.add_subparsers(dest="numerics_cmd", parser_class=Parser)
    so = nus.add_parser("solve", help="entry paths of refracted sunlight for your cases")
    so.add_argument("--input", required=True, help="CSV with columns n,psi_deg")
    so.add_argument("--output", required=True, help="CSV to write")
    nu.set_defaults(fn=cmd_numerics)


def _add_bench(sub):
    bp = sub.add_parser("bench", help="regression benchmarks: against a git revision "
                        "(interleaved), or against this device's baseline")
    bp.add_argument("--against", nargs="?", const="", metavar="REF",
                    help="run this checkout and REF (default: the merge base with main) "
                    "interleaved, decide on paired ratios; exit 1 on a regression or a "
                    "changed image")
    bp.add_argument("--pairs", type=_number(int, 5, 1000), default=10,
                    help="with --against: A/B pairs of processes, in random order")
    bp.add_argument("--save-baseline", action="store_true", help="make this run the baseline")
    bp.add_argument("--compare", action="store_true", help="compare with the baseline (back "
                    "to back, on a quiet machine); exit 1 on a regression or a changed image")
    bp.add_argument("--accept-image", action="store_true", help="with --compare: a changed "
                    "image is deliberate; it becomes the baseline's")
    bp.add_argument("--history", action="store_true", help="draw every recorded run of this "
                    "device over commits, steps marked (results/bench/<device>/history.png)")
    bp.add_argument("--threshold", type=_number(float, 0, 100, lo_open=True), default=0.2,
                    help="slowdown beyond which a significant change is a regression")
    bp.add_argument("--alpha", type=FRACTION, default=0.01, help="with --compare: "
                    "Mann-Whitney significance")
    bp.add_argument("--rounds", type=POSITIVE_INT, help="timed rounds per benchmark "
                    "(default: 9; 3 per process with --against)")
    bp.add_argument("--warmup", type=_number(int, 0, 1000), default=2, help="untimed rounds "
                    "first")
    bp.add_argument("-k", help="pytest -k selection of benchmarks")
    bp.add_argument("--heavy", action="store_true", help="include the 10^6-droplet runs")
    bp.add_argument("--results", default="results/bench", help="where runs and baselines "
                    "go")
    bp.set_defaults(fn=cmd_bench)


def _shard_args(x, shard_spp):
    """What every command that renders GT shards takes (gt, knobs)."""
    x.add_argument("--shard-spp", type=POSITIVE_INT, default=shard_spp,
                   help="samples per pixel of one shard")
    _cluster_args(x, "shards run on them (default: none, one after another here)")
    _gt_set_arg(x)
    _output_args(x)


def _add_gt(sub):
    g = sub.add_parser("gt", help="a ground truth rendered in shards until it converges")
    _scene_args(g)
    _converge_args(g, "")
    _shard_args(g, CONVERGE["shard_spp"])
    g.set_defaults(fn=cmd_gt)


def _add_knobs(sub):
    from harness.gt.knobs import DEFAULTS as KNOBS
    k = sub.add_parser("knobs", help="GT variance against GL-model mismatch over sun radius "
                       "x droplet roughness")
    _scene_args(k)
    k.add_argument("--sun", default="0.25,0.5,1,2", help="sun angular radii, degrees")
    k.add_argument("--roughness", default="0.005,0.01,0.02,0.05,0.1,0.2", help="GGX alphas")
    k.add_argument("--shards", type=_number(int, 6, 1 << 16, what="at least 6 (three groups "
                   "of two halves for the median-of-means floor)"), default=KNOBS["shards"],
                   help="shards per GT")
    _shard_args(k, KNOBS["shard_spp"])
    k.set_defaults(fn=cmd_knobs)


def _add_results(sub):
    c = sub.add_parser("compare", help="two images (.npy/.png) or two result folders")
    c.add_argument("a", help="image (.npy/.png/.exr), render, run, sweep-point or sweep folder")
    c.add_argument("b", help="the same kind as A: the reference of the metrics")
    c.set_defaults(fn=cmd_compare)
    sp = sub.add_parser("score", help="score any renderer's image against a run's ground "
                        "truth with every droplet metric")
    sp.add_argument("run", help="a run folder (summary.json) or a sweep point folder")
    sp.add_argument("image", help="linear .npy or .exr (H x W x 3), or an sRGB .png")
    sp.set_defaults(fn=cmd_score)
    rp = sub.add_parser("report", help="(re)build the HTML report of a run or sweep folder")
    rp.add_argument("run", help="a run or sweep folder")
    _images_arg(rp, None)
    rp.add_argument("--single-file", action="store_true", help="embed the images in "
                    "report.html (one file to mail) instead of PNG files in report-images/")
    rp.set_defaults(fn=cmd_report)
    st = sub.add_parser("settings", help="each backend's --set options: default, range, meaning")
    st.add_argument("backend", nargs="?", help="one backend (default: every installed one)")
    st.set_defaults(fn=cmd_settings)


def build_parser():
    p = Parser(prog="dropbench", description="Benchmark and correctness harness for "
               "real-time droplet rendering.")
    p.add_argument("--json", action="store_true", help="machine-readable output")
    p.add_argument("--quiet", action="store_true", help="print nothing but errors")
    sub = p.add_subparsers(dest="cmd", required=True, parser_class=Parser)
    sub.add_parser("doctor", help="what this machine offers, what is missing").set_defaults(
        fn=cmd_doctor)
    for add in (_add_scene, _add_render, _add_runs, _add_numerics, _add_bench, _add_gt,
                _add_knobs, _add_results):
        add(sub)
    _global_flags_anywhere(p)
    _examples(p)
    return p


EXAMPLES = {
    "doctor": "dropbench doctor",
    "scene new": "dropbench scene new tire-spray --particles 20000 --out my-spray.toml",
    "render": "dropbench render tire-spray --backend gl-tess --set lod_px=2 --out out/tess",
    "run": "dropbench run my-spray.toml --backend gl-tess --backend gl-impostor --gt-spp 256",
    "demo": "dropbench demo",
    "sweep": "dropbench sweep tire-spray --grid particles=1000,10000,100000 "
             "--grid culling=none,cascade --gt-spp 64",
    "numerics": "dropbench numerics",
    "numerics solve": "dropbench numerics solve --input cases.csv --output roots.csv",
    "bench": "dropbench bench --against HEAD~1 -k \"tess and 1e4\"",
    "gt": "dropbench gt tire-spray --target 0.99 --workers 2",
    "knobs": "dropbench knobs close-corner --sun 0.5,1 --roughness 0.01,0.05",
    "compare": "dropbench compare results/sweep-a results/sweep-b",
    "score": "dropbench score results/tire-spray-20261214-101500 my-renderer.exr",
    "report": "dropbench report results/tire-spray-20261214-101500",
    "settings": "dropbench settings gl-impostor",
}


def _examples(p, path=""):
    """An example command line under every (sub)command's --help."""
    for action in p._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sp in action.choices.items():
                key = f"{path} {name}".strip()
                if key in EXAMPLES:
                    sp.epilog = f"example:\n  {EXAMPLES[key]}"
                _examples(sp, key)


def _global_flags_anywhere(p):
    """--json and --quiet after the subcommand too (`dropbench run ... --json`): every
    subcommand parser takes them, defaulting to 'not given' so the top level's value stands."""
    for action in p._actions:
        if isinstance(action, argparse._SubParsersAction):
            for sp in set(action.choices.values()):
                sp.add_argument("--json", action="store_true", default=argparse.SUPPRESS,
                                help="machine-readable output")
                sp.add_argument("--quiet", action="store_true", default=argparse.SUPPRESS,
                                help="print nothing but errors")
                _global_flags_anywhere(sp)


def _terminate(signum, frame):
    """SIGTERM unwinds like Ctrl-C: worker processes are killed, dask clients closed."""
    raise KeyboardInterrupt


def main(argv=None):
    parser = build_parser()
    a = parser.parse_args(argv)
    signal.signal(signal.SIGTERM, _terminate)
    try:
        sys.exit(a.fn(a))
    except InputError as e:
        print(f"error: {e}", file=sys.stderr)
        sys.exit(2)
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        sys.exit(130)
    except BrokenPipeError:            # `dropbench settings | head`: the reader left
        import os
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        sys.exit(141)


if __name__ == "__main__":
    main()
