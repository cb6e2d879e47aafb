"""Where a 10^6 default frame goes: gl-impostor variants of tire spray (seed 1, 1280x720) in one
process: prepare, one warm-up, 5 timed frames (median, IQR), stages after ctx.finish(). Usage:
  OUT=out.jsonl .venv/bin/python docs/measurements/speed_default_1e6.py 1000000 \
      '[{"culling": "cascade"}, {"culling": "cascade", "shade_lod_px": 3}]'
DB_ROOT=<another checkout> times that checkout's backends; SUN_OFF=1 turns the sun off."""
import json, sys, time, os
from pathlib import Path
sys.path.insert(0, os.environ.get("DB_ROOT", str(Path(__file__).resolve().parents[2])))
import numpy as np
from scenes.generators import tire_spray
from backends.gl_impostor import GLImpostorBackend
from backends.gl.lod import projected_radius_px
n = int(sys.argv[1]) if len(sys.argv) > 1 else 1000000
scene = tire_spray(n, 1, resolution=(1280, 720))
import dataclasses as dc
if os.environ.get("SUN_OFF"): scene = dc.replace(scene, sun=dc.replace(scene.sun, irradiance=(0.0, 0.0, 0.0)))
r = projected_radius_px(scene)
print("radius px percentiles 10/50/90/99:", np.percentile(r, [10, 50, 90, 99]).round(2),
      "share < 0.5 / 1 / 2 / 4 px:", [round(float((r < x).mean()), 3) for x in (0.5, 1, 2, 4)])
cfgs = json.loads(sys.argv[2]) if len(sys.argv) > 2 else [{"culling": "cascade"}]
for kv in cfgs:
    b = GLImpostorBackend(); s = b.settings({"warmup": 0, "frames": 1, **kv})
    b.prepare(scene, s); b.render()
    ts, st = [], []
    for _ in range(5):
        t = time.perf_counter(); f = b.render(); ts.append((time.perf_counter() - t) * 1e3); st.append(f.timings_ms)
    med = {k: round(float(np.median([x[k] for x in st])), 1) for k in st[0]}
    rec = dict(root=os.environ.get("DB_ROOT", "this checkout"), sun_off=bool(os.environ.get("SUN_OFF")), settings=kv, median_ms=round(float(np.median(ts)), 1), iqr_ms=round(float(np.subtract(*np.percentile(ts, [75, 25]))), 1), frames_ms=[round(t, 1) for t in ts], stages_median_ms=med, primitives=f.counts["primitives"], device=f.device)
    open(os.environ["OUT"], "a").write(json.dumps(rec) + "\n")
    print(json.dumps(kv), "median", round(float(np.median(ts)), 1), "iqr", round(float(np.subtract(*np.percentile(ts, [75, 25]))), 1), med, "prims", f.counts["primitives"], flush=True)
    b.close()
