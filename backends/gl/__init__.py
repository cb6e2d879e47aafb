"""Shared OpenGL plumbing for the GL backends: headless EGL context, device string, scene
upload (occluders, environment cubemap), the opaque pass, camera uniforms, timing."""
from __future__ import annotations

import ctypes
import ctypes.util
import functools
import hashlib
import math
import os
import re
import time

import numpy as np

from scenes import Scene
from scenes import environment as envmod
import shaders

GL_MAX_TESS_GEN_LEVEL = 0x8E7E


def create_context(device_index: int | None = None):
    import moderngl
    kw = {"backend": "egl", "require": 450}
    if device_index is not None and device_index >= 0:
        kw["device_index"] = int(device_index)
    return moderngl.create_standalone_context(**kw)


def get_integer(pname: int) -> int:
    """glGetIntegerv for limits moderngl does not expose (context must be current)."""
    gl = ctypes.CDLL(ctypes.util.find_library("GL") or "libGL.so.1")
    v = ctypes.c_int(-1)
    gl.glGetIntegerv(pname, ctypes.byref(v))
    return v.value


def device_string(ctx) -> str:
    i = ctx.info
    return f"{i['GL_VENDOR']} | {i['GL_RENDERER']} | {i['GL_VERSION']}"


# One texture unit per sampler, for every GL program: a sampler uniform u_NAME reads unit
# UNIT[NAME] (set once per program by `program`), and `bind` puts textures there.
UNIT = {"env": 0, "opaque_depth": 1, "prev_depth": 2, "acc_color": 3, "acc_transmit": 4,
        "layer_color": 5, "layer_transmit": 6, "hiz": 7, "prev_id": 8, "opaque_color": 9,
        "tex": 10, "probe": 11, "sun_table": 12, "env_table": 13,
        "env_table_t": 14, "medium": 15, "medium_table": 16, "medium_table_sun": 17,
        "medium_light": 18, "medium_sun": 19, "occ_nodes": 20, "occ_tris": 21, "occ_tex": 22,
        "sun_orders": 23, "sun_exit": 24}


class ShaderError(RuntimeError):
    """A GLSL compile or link error, its locations written as file:line."""


def program(ctx, defines=None, varyings=(), **stages):
    """Compile a program from shader files: program(ctx, vertex_shader='x.vert', ...). Its
    sampler uniforms are pointed at their UNIT; prog.extra keeps the source text, so
    set_uniforms can tell a misspelt name from one the compiler optimised away."""
    import moderngl
    src = {k: shaders.source(v, defines) for k, v in stages.items()}
    try:
        prog = ctx.program(varyings=varyings, **src)
    except moderngl.Error as e:
        raise ShaderError(shaders.explain(str(e))) from None
    prog.extra = {"source": "\n".join(src.values()), "files": tuple(stages.values())}
    set_uniforms(prog, {f"u_{k}": v for k, v in UNIT.items() if f"u_{k}" in prog})
    return prog


def compute(ctx, name, defines=None):
    """A compute shader from a shader file (errors as file:line, like `program`)."""
    import moderngl
    src = shaders.source(name, defines)
    try:
        prog = ctx.compute_shader(src)
    except moderngl.Error as e:
        raise ShaderError(shaders.explain(str(e))) from None
    prog.extra = {"source": src, "files": (name,)}
    set_uniforms(prog, {f"u_{k}": v for k, v in UNIT.items()
                        if prog.get(f"u_{k}", None) is not None})
    return prog


@functools.lru_cache(maxsize=64)
def _identifiers(source: str) -> frozenset:
    """The identifiers in a program's source, found once per source text (a regex per uniform
    and program over the expanded source was a quarter of a GL prepare)."""
    return frozenset(re.findall(r"\w+", source))


def set_uniforms(progs, values: dict):
    """Set uniforms on one program or on a group sharing them. A name declared by none of
    the group's sources is a mistake (KeyError); one declared but optimised out is skipped."""
    progs = progs if isinstance(progs, (list, tuple)) else [progs]
    for k in values:
        if not any(k in _identifiers(p.extra["source"]) if k.isidentifier() else
                   re.search(rf"\b{k}\b", p.extra["source"]) for p in progs):
            raise KeyError(f"no program of {[p.extra['files'] for p in progs]} declares {k}")
    for prog in progs:
        for k, v in values.items():
            u = prog.get(k, None)               # (a compute shader has no `in`)
            if u is not None:
                if isinstance(v, np.ndarray) and v.shape == (4, 4):
                    u.write(v.T.astype("f4").tobytes())      # GL is column-major
                else:
                    u.value = v


def bind(textures: dict):
    """name -> texture: each on its UNIT."""
    for k, tex in textures.items():
        tex.use(UNIT[k])


def camera_uniforms(scene) -> dict:
    """The uniforms of shaders/camera.glsl, for a Scene's camera or a Camera."""
    cam = getattr(scene, "camera", scene)
    r, u, b = cam.basis()
    return {"u_view": cam.view_matrix(), "u_proj": cam.projection_matrix(),
            "u_eye": tuple(cam.position), "u_cam_back": tuple(b), "u_cam_right": tuple(r),
            "u_cam_up": tuple(u)}


def inv_view_proj(scene) -> np.ndarray:
    """NDC -> world, for the shaders that rebuild a pixel's ray (sky, impostor)."""
    cam = getattr(scene, "camera", scene)
    return np.linalg.inv(cam.projection_matrix() @ cam.view_matrix())


def frustum_uniform(scene: Scene):
    cam = scene.camera
    ty = math.tan(math.radians(cam.fov_y_deg) / 2)
    return (ty * cam.aspect, ty, cam.near, cam.far)


class Timer:
    """Host-clock stage timer; finishes GL work before every read (timer queries are not
    trusted on llvmpipe)."""

    def __init__(self, ctx):
        self.ctx, self.stages = ctx, {}
        ctx.finish()
        self.t = time.perf_counter()

    def lap(self, name):
        self.ctx.finish()
        t = time.perf_counter()
        self.stages[name] = self.stages.get(name, 0.0) + (t - self.t) * 1e3
        self.t = t


@functools.lru_cache(maxsize=4)
def _cubemap(env, n):
    """The environment's cubemap bake and its digest, once per process and environment (a
    prepare took 0.1 s for it; tests and sweeps prepare one scene many times)."""
    cube = np.ascontiguousarray(envmod.bake_cubemap(env, n))
    cube.flags.writeable = False
    return cube, hashlib.sha256(cube.tobytes()).hexdigest()


class OpaqueScene:
    """Occluders (unlit, textured) and the environment, drawn into colour + depth textures:
    the background droplets occlude and culling tests against."""

    def __init__(self, ctx, scene: Scene, size):
        import moderngl
        self.ctx, self.size = ctx, size
        env = scene.environment
        self.has_env = env.type != "none" and env.intensity > 0
        self.env_tex = None
        self.env_digest = None        # what the environment holds, for the bake cache
        self.brightest = 0.0      # the brightest radiance anything behind a droplet can show
        if self.has_env:
            n = envmod.CUBE_SIZE
            cube, self.env_digest = _cubemap(env, n)
            self.brightest = float(cube.max())
            self.env_tex = ctx.texture_cube((n, n), 3, dtype="f4",
                                            data=cube.tobytes())
            self.env_tex.filter = (moderngl.LINEAR, moderngl.LINEAR)
        defs = {"HAS_ENV": self.has_env}
        self.sky = program(ctx, defs, vertex_shader="fullscreen.vert", fragment_shader="sky.frag")
        self.sky_vao = ctx.vertex_array(self.sky, [])
        self.occ_prog = program(ctx, None, vertex_shader="occluder.vert",
                                fragment_shader="occluder.frag")
        self.meshes = []
        for occ in scene.occluders:
            p, uv, f = occ.mesh()
            vbo = ctx.buffer(np.concatenate([p, uv], axis=1).astype("f4").tobytes())
            ibo = ctx.buffer(f.astype("i4").tobytes())
            vao = ctx.vertex_array(self.occ_prog, [(vbo, "3f 2f", "in_pos", "in_uv")],
                                   index_buffer=ibo, index_element_size=4)
            img = occ.texture.bake(256)
            self.brightest = max(self.brightest, float(img.max()))
            tex = ctx.texture((256, 256), 3, dtype="f4", data=img.tobytes())
            tex.filter = (moderngl.NEAREST, moderngl.NEAREST)
            tex.repeat_x = tex.repeat_y = False
            self.meshes.append((vao, tex, vbo, ibo))
        self.color = ctx.texture(size, 4, dtype="f4")
        self.depth = ctx.depth_texture(size)
        self.depth.compare_func = ""
        self.fbo = ctx.framebuffer([self.color], self.depth)
        set_uniforms([self.sky, self.occ_prog], {**camera_uniforms(scene),
                                                 "u_inv_view_proj": inv_view_proj(scene)})

    def draw(self, viewport=None, camera=None):
        """The opaque scene into the target; viewport (x, y, w, h) and camera: one tile of the
        target seen from another camera (the probe's faces); the whole target is cleared only
        when no viewport is given."""
        import moderngl
        ctx = self.ctx
        self.fbo.use()
        if viewport is None:
            ctx.viewport = (0, 0, *self.size)
            self.fbo.clear(0, 0, 0, 1, depth=1.0)
        else:
            ctx.viewport = viewport
        if camera is not None:
            set_uniforms([self.sky, self.occ_prog], {
                **camera_uniforms(camera), "u_inv_view_proj": inv_view_proj(camera)})
        ctx.disable(moderngl.CULL_FACE | moderngl.BLEND)
        ctx.enable(moderngl.DEPTH_TEST)
        ctx.depth_func = "<"
        for vao, tex, _, _ in self.meshes:
            bind({"tex": tex})
            vao.render(moderngl.TRIANGLES)
        # the sky last, at the far plane, only where no occluder is (early depth test: the
        # ground and the car cover half the tire-spray frame)
        if self.env_tex is not None:
            bind({"env": self.env_tex})
        ctx.depth_func = "<="           # (it writes depth 1 where depth is 1)
        self.sky_vao.render(moderngl.TRIANGLES, vertices=3)
        ctx.depth_func = "<"
        ctx.disable(moderngl.DEPTH_TEST)


def read_rgba(fbo, size) -> tuple[np.ndarray, np.ndarray]:
    """Framebuffer written top row first, colour (attachment 0, RGB read) and coverage
    (attachment 1, one channel) -> (H, W, 3) and (H, W) float32. Read straight into the
    arrays, each packed by the driver: at 1280 x 720 a few ms, against 16 ms for numpy to
    split and flip one RGBA read."""
    w, h = size
    rgb = np.empty((h, w, 3), np.float32)
    cov = np.empty((h, w), np.float32)
    fbo.read_into(rgb, components=3, attachment=0, dtype="f4")
    fbo.read_into(cov, components=1, attachment=1, dtype="f4")
    return rgb, cov


def egl_device_env():
    """EGL device index from DROPBENCH_EGL_DEVICE, else None (the driver's default)."""
    v = os.environ.get("DROPBENCH_EGL_DEVICE")
    return int(v) if v not in (None, "") else None
