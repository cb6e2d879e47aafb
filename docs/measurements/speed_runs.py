"""Frame time per configuration, in one process, one after another: prepare, 1 warm-up,
5 timed frames (median, IQR); device string recorded. Usage (from the repository root):
  .venv/bin/python docs/measurements/speed_runs.py \
      '[[10000, [1280, 720], "gl-impostor", {"shade_lod_px": 4}], [10000, [1280, 720], "vtk-sphere", {}]]' out.json
DB_ROOT=<another checkout> times that checkout's backends instead."""
import json, sys, time
sys.path.insert(0, __import__('os').environ.get('DB_ROOT', str(__import__('pathlib').Path(__file__).resolve().parents[2])))
import numpy as np
from scenes.generators import tire_spray
from backends.gl_impostor import GLImpostorBackend
from backends.gl_tess import GLTessBackend
from backends.vtk_peers import VTKSphereBackend
B = {"gl-impostor": GLImpostorBackend, "gl-tess": GLTessBackend, "vtk-sphere": VTKSphereBackend}
out = []
def run(n, res, name, **kv):
    scene = tire_spray(n, 1, resolution=res)
    b = B[name](); s = b.settings({"warmup": 0, "frames": 1, **kv})
    t0 = time.perf_counter(); b.prepare(scene, s); prep = time.perf_counter() - t0
    b.render()
    ts = []
    for _ in range(5):
        t = time.perf_counter(); f = b.render(); ts.append((time.perf_counter() - t) * 1e3)
    q = np.percentile(ts, [25, 50, 75])
    rec = dict(n=n, res=f"{res[0]}x{res[1]}", backend=name, settings=kv, prepare_s=round(prep, 3),
               median_ms=round(q[1], 1), iqr_ms=round(q[2] - q[0], 1),
               stages=getattr(f, "timings_ms", {}), groups=f.counts.get("groups"), device=f.device)
    out.append(rec); print(json.dumps(rec), flush=True)
    b.close()
    return f
cfgs = json.loads(sys.argv[1])
for c in cfgs:
    run(c[0], tuple(c[1]), c[2], **c[3])
json.dump(out, open(sys.argv[2], "w"), indent=1)
