"""`dropbench doctor`: what this machine offers for each backend, and the fix for what is
missing. Each probe runs in its own subprocess, since a broken driver or libLLVM can abort
the process that loads it."""
from __future__ import annotations

import time

from backends.mitsuba.variants import VARIANTS
from harness.jobs import fingerprint
from harness.jobs.probe import probe

GL_PROBE = r"""
import json, struct, sys
out = {}
try:
    from backends import gl
    import moderngl, numpy as np
    ctx = gl.create_context(gl.egl_device_env())
    i = ctx.info
    out.update(vendor=i["GL_VENDOR"], renderer=i["GL_RENDERER"], version=i["GL_VERSION"],
               max_tess_level=gl.get_integer(gl.GL_MAX_TESS_GEN_LEVEL))
    V = "#version 450 core\n"
    def check(name, fn):
        try:
            fn(); out[name] = True
        except Exception as e:
            out[name] = f"failed: {str(e).splitlines()[0][:120]}"
    def tess():
        ctx.program(vertex_shader=V + "in vec4 p; out vec4 vp; void main(){vp=p;}",
            tess_control_shader=V + "layout(vertices=1) out; in vec4 vp[]; out vec4 cp[];"
              "void main(){cp[gl_InvocationID]=vp[0]; gl_TessLevelOuter[0]=2.0;"
              "gl_TessLevelOuter[1]=2.0; gl_TessLevelOuter[2]=2.0; gl_TessLevelOuter[3]=2.0;"
              "gl_TessLevelInner[0]=2.0; gl_TessLevelInner[1]=2.0;}",
            tess_evaluation_shader=V + "layout(quads) in; in vec4 cp[];"
              "void main(){gl_Position=vec4(gl_TessCoord.xy,0,1);}",
            fragment_shader=V + "out vec4 c; void main(){c=vec4(1);}")
    def geometry():
        ctx.program(vertex_shader=V + "void main(){gl_Position=vec4(0);}",
            geometry_shader=V + "layout(points) in; layout(points, max_vertices=1) out;"
              "void main(){gl_Position=gl_in[0].gl_Position; EmitVertex();}",
            fragment_shader=V + "out vec4 c; void main(){c=vec4(1);}")
    def feedback():
        prog = ctx.program(vertex_shader=V + "in float x; out float y; void main(){y=2.0*x;}",
                           varyings=["y"])
        src = ctx.buffer(np.array([1, 2, 3], "f4").tobytes()); dst = ctx.buffer(reserve=12)
        fbo = ctx.simple_framebuffer((4, 4)); fbo.use()   # TF needs a framebuffer bound
        ctx.vertex_array(prog, [(src, "f", "x")]).transform(dst, moderngl.POINTS)
        got = np.frombuffer(dst.read(), "f4")
        assert np.allclose(got, [2, 4, 6]), f"captured {got}"
    def compute():
        cs = ctx.compute_shader(V + "layout(local_size_x=4) in; layout(std430, binding=0)"
                                " buffer B { float v[]; }; void main(){v[gl_GlobalInvocationID.x]"
                                " = float(gl_GlobalInvocationID.x);}")
        b = ctx.buffer(reserve=16); b.bind_to_storage_buffer(0); cs.run(1); ctx.finish()
        assert np.allclose(np.frombuffer(b.read(), "f4"), [0, 1, 2, 3])
    for n, f in (("tessellation", tess), ("geometry_shader", geometry),
                 ("transform_feedback", feedback), ("compute_shader", compute)):
        check(n, f)
except Exception as e:
    out["error"] = str(e).splitlines()[0][:300] if str(e) else type(e).__name__
print(json.dumps(out))
"""

MI_PROBE = r"""
import json, sys, time
from backends.mitsuba.llvm import ensure_drjit_llvm
llvm = ensure_drjit_llvm()
import mitsuba as mi
variant = sys.argv[1]
out = {"libllvm": llvm}
try:
    mi.set_variant(variant)
    t = time.perf_counter()
    scene = mi.load_dict({"type": "scene", "integrator": {"type": "path"},
        "sensor": {"type": "perspective", "film": {"type": "hdrfilm", "width": 8, "height": 8}},
        "e": {"type": "constant"}})
    import numpy as np
    img = np.asarray(mi.render(scene, spp=4))
    out.update(ok=bool(np.isfinite(img).all() and img.mean() > 0), seconds=time.perf_counter()-t,
               mean=float(img.mean()))
except Exception as e:
    out.update(ok=False, error=str(e).splitlines()[0][:300] if str(e) else type(e).__name__)
print(json.dumps(out))
"""

def collect() -> dict:
    from backends.mitsuba.llvm import candidates, find_libllvm
    t = time.perf_counter()
    report = {"machine": fingerprint.machine(), "gl": probe(GL_PROBE),
              "libllvm": {"in_use": find_libllvm(),
                          "installed": [f"{m}: {p}" for m, p in candidates()]},
              "mitsuba": {v: probe(MI_PROBE, v) for v in VARIANTS}}
    report["seconds"] = time.perf_counter() - t
    return report


def problems(rep: dict) -> list[str]:
    fixes = []
    g = rep["gl"]
    if "error" in g:
        fixes.append(f"OpenGL over EGL failed ({g['error']}): install Mesa's EGL driver: "
                     "apt-get install -y libegl1 libgl1 libegl-mesa0 libgl1-mesa-dri")
    else:
        for cap in ("tessellation", "geometry_shader", "transform_feedback", "compute_shader"):
            if g.get(cap) is not True:
                fixes.append(f"GL {cap} {g.get(cap)}: gl-tess needs an OpenGL 4.5 driver with it")
    if not any(r.get("ok") for r in rep["mitsuba"].values()):
        fixes.append("no Mitsuba variant renders: reinstall with ./dropbench (it pins mitsuba "
                     "and drjit)")
    if not rep["libllvm"]["in_use"]:
        fixes.append("no libLLVM >= 16 for Dr.Jit's LLVM backend: apt-get install -y libllvm19")
    return fixes


def format_report(rep: dict) -> str:
    m, g = rep["machine"], rep["gl"]
    lines = [f"CPU      {m['cpu']} ({m['cores']} cores), {m['memory_gib']} GiB",
             f"Python   {m['python']}; " + ", ".join(f"{k} {v}" for k, v in m["packages"].items())]
    if "error" in g:
        lines.append(f"OpenGL   FAILED: {g['error']}")
    else:
        lines.append(f"OpenGL   {g['vendor']} | {g['renderer']} | {g['version']}")
        caps = ", ".join(f"{k.replace('_', ' ')} {'ok' if g.get(k) is True else g.get(k)}"
                         for k in ("tessellation", "geometry_shader", "transform_feedback",
                                   "compute_shader"))
        lines.append(f"         {caps}; max tess level {g['max_tess_level']}")
    lines.append(f"libLLVM  in use: {rep['libllvm']['in_use'] or 'none >= 16'}; installed: "
                 + ", ".join(rep["libllvm"]["installed"]))
    for v, r in rep["mitsuba"].items():
        state = f"ok ({r['seconds']:.1f} s tiny render)" if r.get("ok") else \
            f"unavailable: {r.get('error', 'rendered nothing')}"
        lines.append(f"Mitsuba  {v:12s} {state}")
    fixes = problems(rep)
    lines.append("Status   " + ("ready: the main job can run" if not fixes else "NOT READY"))
    lines += [f"  fix: {f}" for f in fixes]
    return "\n".join(lines)
