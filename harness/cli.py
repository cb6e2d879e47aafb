"""dropbench command line. Bad input prints one line naming the field and exits 2."""
from __future__ import annotations

import argparse
import json
import sys
from datetime import datetime, timezone
from pathlib import Path

from scenes import InputError

RESULTS = Path("results")


def _scene_args(p):
    p.add_argument("scene", help="preset name (tire-spray, rain, cloud, vof, "
                   "hard-cases:CASE) or a .toml scene file")
    p.add_argument("--particles", type=int, help="droplet count (presets)")
    p.add_argument("--seed", type=int, help="generator seed (presets)")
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
        print(json.dumps(obj, indent=2, default=str))
    elif not a.quiet:
        print(text)


# --- commands --------------------------------------------------------------------------

def cmd_doctor(a):
    from . import doctor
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
    from . import render_job
    from backends.base import load_backend
    cls = load_backend(a.backend)
    ok, why = cls.available()
    if not ok:
        print(f"error: backend {a.backend} is not available here: {why}", file=sys.stderr)
        return 3
    res = _scene(a)         # validate the scene in this process first: clean errors
    job = {"scene": a.scene, "particles": a.particles, "seed": a.seed,
           "resolution": list(res.camera.resolution), "backend": a.backend,
           "settings": _settings(a.set), "out": a.out}
    cls().settings(job["settings"])
    r = render_job.run(job)
    if r.get("cache_hit"):
        text = f"{a.backend}: {r['scene']['id']}  GT cache hit ({r['cached_from']}) -> {a.out}/"
    else:
        text = (f"{a.backend}: {r['scene']['id']}  frame {r['frame_ms']:.1f} ms (IQR "
                f"{r['frame_ms_iqr']:.1f}), {r['droplets_per_s']:.3g} droplets/s -> {a.out}/")
    _emit(a, r, text)
    return 0


def cmd_demo(a):
    """The main job: the default scene with every available backend, and a report."""
    from backends.base import registry
    from . import isolate, report
    scene = _scene(a)
    stamp = datetime.now(timezone.utc).strftime("%Y%m%d-%H%M%S")
    run_dir = Path(a.results) / f"{scene.name.replace(':', '_')}-{stamp}"
    entries = []
    for name, ep in sorted(registry().items()):
        cls = ep.load()
        ok, why = cls.available()
        if not ok:
            entries.append({"status": "unavailable", "backend": name, "reason": why})
            continue
        if not a.quiet:
            print(f"rendering {scene.id} with {name} ...", file=sys.stderr)
        job = {"scene": a.scene, "particles": a.particles, "seed": a.seed,
               "resolution": list(scene.camera.resolution), "backend": name,
               "settings": _settings(a.set) if name in (a.backend or [name]) else {},
               "out": str(run_dir / name)}
        entries.append(isolate.run_isolated(job, timeout_s=a.timeout))
    path = report.write_run(run_dir, scene, entries)
    lines = [f"{e['backend']:12s} " + (f"{e['frame_ms']:9.1f} ms/frame  {e['device']}"
             if e["status"] == "ok" else f"{e['status']}: {e.get('reason', '')}")
             for e in entries]
    _emit(a, {"run": str(run_dir), "report": str(path), "entries": entries},
          "\n".join(lines + [f"report: {path}"]))
    return 0 if any(e["status"] == "ok" for e in entries) else 1


def build_parser():
    p = argparse.ArgumentParser(prog="dropbench", description="Benchmark and correctness "
                                "harness for real-time droplet rendering.")
    p.add_argument("--json", action="store_true", help="machine-readable output")
    p.add_argument("--quiet", action="store_true", help="print nothing but errors")
    sub = p.add_subparsers(dest="cmd", required=True)

    d = sub.add_parser("doctor", help="what this machine offers, what is missing")
    d.set_defaults(fn=cmd_doctor)

    sc = sub.add_parser("scene", help="scene files")
    scs = sc.add_subparsers(dest="scene_cmd", required=True)
    n = scs.add_parser("new", help="write a preset as FILE.toml + FILE.npz")
    _scene_args(n)
    n.add_argument("--out", required=True, help="FILE.toml")
    n.set_defaults(fn=cmd_scene_new)

    r = sub.add_parser("render", help="render one scene with one backend")
    _scene_args(r)
    r.add_argument("--backend", required=True)
    r.add_argument("--set", action="append", metavar="KEY=VALUE", help="backend setting")
    r.add_argument("--out", required=True, help="output folder")
    r.set_defaults(fn=cmd_render)

    m = sub.add_parser("demo", help="the main job: default scene, every available backend, "
                       "report under results/")
    m.add_argument("scene", nargs="?", default="tire-spray")
    m.add_argument("--particles", type=int)
    m.add_argument("--seed", type=int)
    m.add_argument("--resolution")
    m.add_argument("--backend", action="append", help="apply --set only to these backends")
    m.add_argument("--set", action="append", metavar="KEY=VALUE")
    m.add_argument("--results", default=str(RESULTS))
    m.add_argument("--timeout", type=float, default=1800, help="seconds per backend")
    m.set_defaults(fn=cmd_demo)
    return p


def main(argv=None):
    parser = build_parser()
    a = parser.parse_args(argv)
    try:
        sys.exit(a.fn(a))
    except InputError as e:
        print(f"error: {e}", file=sys.stderr)
        sys.exit(2)
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        sys.exit(130)


if __name__ == "__main__":
    main()
