"""Peer backends: droplets as a ParaView user sees them, drawn by VTK's own sphere renderers —
`vtk-sphere` (vtkOpenGLSphereMapper: ray-cast sphere impostors, VTK's molecule and particle
path) and `vtk-gaussian` (vtkPointGaussianMapper with ParaView's "Sphere" splat shader). A
third-party backend in its own module, registered in the `dropbench.backends` entry-point group
like any other (the README's "Add a backend" uses it as the example).

Same scene: the camera (VTK's vertical view angle, the scene's clipping planes), the occluders
as unlit meshes with the very triangles and checker textures the GL pass draws
(scenes.shapes), the sky as a skybox of the baked environment cubemap, and the droplets lit the
way VTK offers: PBR with image-based lighting from that cubemap plus the sun as a directional
light (`lighting=pbr`), or Phong and the sun (`phong`). A frame is finished when its pixels
are read back. VTK renders into an 8-bit linear framebuffer, as a ParaView window does (its
textures are 8-bit sRGB, decoded on the GPU), so dark radiance is coarser than in the float GL
backends: that is part of what the peer is measured at."""
from __future__ import annotations

import os
import time

import numpy as np

from scenes import Scene
from .base import Backend, Frame, Option
from .display import tonemap

# headless: EGL, no X (must be set before VTK's OpenGL module loads)
os.environ.setdefault("VTK_DEFAULT_OPENGL_WINDOW", "vtkEGLRenderWindow")

IBL_IRRADIANCE_PX, IBL_PREFILTER_PX, IBL_PREFILTER_SAMPLES = 16, 32, 64
# VTK's split-sum BRDF table: 512 px by default, 0.8 s of each prepare on llvmpipe; at 128 px
# (a smooth function, read bilinearly) the droplets' images were bit-identical (tire spray)
LUT_PX = 128

# ParaView's "Sphere" shader preset for the Point Gaussian representation
SPHERE_SPLAT = """//VTK::Color::Impl
float dist = dot(offsetVCVSOutput.xy,offsetVCVSOutput.xy);
if (dist > 1.0) {
  discard;
} else {
  float scale = (1.0 - dist);
  ambientColor *= scale;
  diffuseColor *= scale;
}
"""


def _vtk():
    """VTK's modules, loaded on first use (an import that finds no EGL must not abort the
    harness: available() runs in a probe subprocess)."""
    import vtkmodules.vtkRenderingOpenGL2  # noqa: F401  (the OpenGL implementations)
    import vtkmodules.vtkInteractionStyle  # noqa: F401
    from vtkmodules import vtkCommonCore, vtkCommonDataModel, vtkRenderingCore
    return vtkCommonCore, vtkCommonDataModel, vtkRenderingCore


def _window(w, h):
    _, _, rc = _vtk()
    win = rc.vtkRenderWindow()
    win.SetOffScreenRendering(1)
    win.SetSize(int(w), int(h))
    win.SetMultiSamples(0)
    # a linear framebuffer, as ParaView's (an sRGB one is not offered by EGL offscreen here:
    # measured, the request is ignored), read back as linear 8-bit
    win.SetUseSRGBColorSpace(False)
    return win


def _renderer_string(win) -> str:
    caps = win.ReportCapabilities() or ""
    line = next((ln for ln in caps.splitlines() if "renderer string" in ln.lower()), "")
    from vtkmodules.vtkCommonCore import vtkVersion
    return f"VTK {vtkVersion.GetVTKVersion()} | {line.split(':', 1)[-1].strip() or 'unknown'}"


def _image(linear: np.ndarray):
    """(H, W, 3) linear radiance, row 0 = VTK's first row (its y = 0) -> an 8-bit sRGB
    vtkImageData (the texture is flagged sRGB: the GPU decodes it to linear, as a ParaView
    user's image textures are)."""
    from vtkmodules.util.numpy_support import numpy_to_vtk
    from vtkmodules.vtkCommonDataModel import vtkImageData
    h, w = linear.shape[:2]
    img = vtkImageData()
    img.SetDimensions(w, h, 1)
    srgb = (tonemap(linear) * 255 + 0.5).astype(np.uint8)
    arr = numpy_to_vtk(np.ascontiguousarray(srgb).reshape(-1, 3), deep=True)
    arr.SetName("radiance")
    img.GetPointData().SetScalars(arr)
    return img


def _texture(rc, **flags):
    tex = rc.vtkTexture()
    tex.SetColorModeToDirectScalars()          # the bytes are colours, not values to map
    tex.UseSRGBColorSpaceOn()
    for k, v in flags.items():
        getattr(tex, f"{k}{'On' if v else 'Off'}")()
    return tex


def _cube_texture(scene: Scene, size=None):
    from scenes import environment as envmod
    _, _, rc = _vtk()
    cube = envmod.bake_cubemap(scene.environment, size or envmod.CUBE_SIZE)
    tex = _texture(rc, CubeMap=True, Interpolate=True, Mipmap=True)
    for i in range(6):                        # +X -X +Y -Y +Z -Z, rows as GL uploads them
        tex.SetInputDataObject(i, _image(cube[i]))
    return tex


def _mesh_actor(occ):
    from vtkmodules.util.numpy_support import numpy_to_vtk, numpy_to_vtkIdTypeArray
    cc, dm, rc = _vtk()
    p, uv, f = occ.mesh()
    poly = dm.vtkPolyData()
    pts = cc.vtkPoints()
    pts.SetData(numpy_to_vtk(np.ascontiguousarray(p, np.float32), deep=True))
    poly.SetPoints(pts)
    cells = dm.vtkCellArray()
    cells.SetData(numpy_to_vtkIdTypeArray(np.arange(0, 3 * len(f) + 1, 3, dtype=np.int64),
                                          deep=True),
                  numpy_to_vtkIdTypeArray(np.ascontiguousarray(f, np.int64).ravel(), deep=True))
    poly.SetPolys(cells)
    tc = numpy_to_vtk(np.ascontiguousarray(uv, np.float32), deep=True)
    tc.SetName("uv")
    poly.GetPointData().SetTCoords(tc)
    tex = _texture(rc, Interpolate=False, Repeat=False, EdgeClamp=True)   # nearest, as GL
    tex.SetInputDataObject(_image(occ.texture.bake(256)))     # row 0 = v = 0, as in GL
    mapper = rc.vtkPolyDataMapper()
    mapper.SetInputData(poly)
    mapper.ScalarVisibilityOff()
    actor = rc.vtkActor()
    actor.SetMapper(mapper)
    actor.SetTexture(tex)
    prop = actor.GetProperty()
    prop.LightingOff()                        # unlit: its texture is its radiance
    prop.SetColor(1, 1, 1)
    prop.BackfaceCullingOff()
    return actor


def _droplet_points(scene: Scene):
    from vtkmodules.util.numpy_support import numpy_to_vtk, numpy_to_vtkIdTypeArray
    cc, dm, _ = _vtk()
    d = scene.droplets
    poly = dm.vtkPolyData()
    pts = cc.vtkPoints()
    pts.SetData(numpy_to_vtk(np.ascontiguousarray(d.centers, np.float32), deep=True))
    poly.SetPoints(pts)
    # one vertex cell per point: the sphere mapper draws cells (the gaussian one points)
    n = len(d)
    verts = dm.vtkCellArray()
    verts.SetData(numpy_to_vtkIdTypeArray(np.arange(n + 1, dtype=np.int64), deep=True),
                  numpy_to_vtkIdTypeArray(np.arange(n, dtype=np.int64), deep=True))
    poly.SetVerts(verts)
    r = numpy_to_vtk(np.ascontiguousarray(d.radii, np.float32), deep=True)
    r.SetName("radius")
    poly.GetPointData().AddArray(r)
    return poly


class _VTKPeer(Backend):
    options = {
        "lighting": Option("pbr", "pbr: VTK's PBR with image-based lighting from the scene's "
                           "environment and the sun; phong: Phong shading and the sun", str,
                           choices=("pbr", "phong")),
        "opacity": Option(1.0, "droplet opacity (below 1: VTK sorts the translucent droplets "
                          "with depth peeling)", lo=0.05, hi=1.0),
    }

    @classmethod
    def available(cls):
        try:
            win = _window(8, 8)
            _, _, rc = _vtk()
            win.AddRenderer(rc.vtkRenderer())
            win.Render()
            s = _renderer_string(win)
            win.Finalize()
            return True, s
        except Exception as e:         # noqa: BLE001 - any failure means: not here
            return False, f"VTK cannot render offscreen here ({type(e).__name__}: {e})"

    def prepare(self, scene: Scene, settings: dict) -> None:
        _, _, rc = _vtk()
        self.scene, self.st = scene, settings
        k = settings["supersample"]
        w, h = scene.camera.resolution
        self.size = (w * k, h * k)
        self.win = _window(*self.size)
        ren = rc.vtkRenderer()
        self.win.AddRenderer(ren)
        self._camera(ren, scene)
        env = scene.environment
        cube = _cube_texture(scene) if env.type != "none" and env.intensity > 0 else None
        if cube is not None:
            sky = rc.vtkSkybox()
            sky.SetTexture(cube)
            sky.SetProjectionToCube()
            ren.AddActor(sky)
        else:
            ren.SetBackground(0, 0, 0)
        for occ in scene.occluders:
            ren.AddActor(_mesh_actor(occ))
        ren.RemoveAllLights()
        ren.AutomaticLightCreationOff()
        sun = rc.vtkLight()
        sun.SetLightTypeToSceneLight()
        sun.SetPositional(False)
        d = -np.asarray(scene.sun.direction, np.float64)
        sun.SetPosition(*(d / np.linalg.norm(d)))
        sun.SetFocalPoint(0, 0, 0)
        irr = np.asarray(scene.sun.irradiance, np.float64)
        sun.SetColor(*(irr / max(irr.max(), 1e-9)))
        sun.SetIntensity(float(irr.max()) / np.pi)    # a Lambert surface facing it: E / pi
        ren.AddLight(sun)
        self.mapper_name = None
        if len(scene.droplets):
            actor = rc.vtkActor()
            mapper = self._mapper(_droplet_points(scene))
            self.mapper_name = type(mapper).__name__
            actor.SetMapper(mapper)
            self._material(actor.GetProperty(), scene, settings)
            ren.AddActor(actor)
            if settings["lighting"] == "pbr" and cube is not None:
                ren.UseImageBasedLightingOn()
                # the prefiltered map is as large as its input: the lighting gets its own
                # small cube (the full-size one's first render did not finish in 10 minutes
                # on llvmpipe); 32 px irradiance, 64 px prefiltered faces bake in ~1 s here
                ren.SetEnvironmentTexture(_cube_texture(scene, IBL_PREFILTER_PX), False)
                ren.UseSphericalHarmonicsOff()     # VTK computes them for 2D images only
                ren.GetEnvMapIrradiance().SetIrradianceSize(IBL_IRRADIANCE_PX)
                ren.GetEnvMapPrefiltered().SetPrefilterMaxSamples(IBL_PREFILTER_SAMPLES)
                ren.GetEnvMapLookupTable().SetLUTSize(LUT_PX)
        if settings["opacity"] < 1:
            ren.UseDepthPeelingOn()
            ren.SetMaximumNumberOfPeels(8)
        self.win.Render()                      # compile shaders, upload, bake IBL maps
        self.device = _renderer_string(self.win)

    def _camera(self, ren, scene):
        c = scene.camera
        cam = ren.GetActiveCamera()
        cam.SetPosition(*c.position)
        cam.SetFocalPoint(*c.target)
        cam.SetViewUp(*c.up)
        cam.SetViewAngle(c.fov_y_deg)           # vertical, as the scene's
        cam.SetClippingRange(c.near, c.far)

    def _material(self, prop, scene, settings):
        m = scene.material
        # clear water: white; its absorption tints it the way a thin drop would look
        tint = np.exp(-np.asarray(m.absorption, np.float64) * 1e-3)
        prop.SetColor(*tint)
        prop.SetOpacity(settings["opacity"])
        if settings["lighting"] == "pbr":
            prop.SetInterpolationToPBR()
            prop.SetMetallic(0.0)
            prop.SetRoughness(float(np.sqrt(m.roughness)))   # VTK's roughness: sqrt(GGX alpha)
            prop.SetBaseIOR(m.ior)
        else:
            prop.SetInterpolationToPhong()
            prop.SetAmbient(0.1)
            prop.SetDiffuse(0.7)
            prop.SetSpecular(0.5)
            prop.SetSpecularPower(80.0)

    def _mapper(self, poly):
        raise NotImplementedError

    def render(self) -> Frame:
        from vtkmodules.vtkCommonCore import vtkUnsignedCharArray
        t0 = time.perf_counter()
        self.win.Render()
        t1 = time.perf_counter()
        w, h = self.size
        buf = vtkUnsignedCharArray()
        self.win.GetRGBACharPixelData(0, 0, w - 1, h - 1, 0, buf)   # returns when finished
        from vtkmodules.util.numpy_support import vtk_to_numpy
        img = vtk_to_numpy(buf).reshape(h, w, 4)[::-1, :, :3].astype(np.float32) / 255
        t2 = time.perf_counter()
        k = self.st["supersample"]
        if k > 1:
            H, W = h // k, w // k
            img = img.reshape(H, k, W, k, 3).mean(axis=(1, 3))
        return Frame(img.astype(np.float32), {"render": (t1 - t0) * 1e3,
                                             "readback": (t2 - t1) * 1e3},
                     {"droplets": len(self.scene.droplets)}, self.device,
                     extra={"vtk_mapper": self.mapper_name})

    def close(self) -> None:
        win = getattr(self, "win", None)
        if win is not None:
            win.Finalize()
            self.win = None


class VTKSphereBackend(_VTKPeer):
    """vtkOpenGLSphereMapper: each droplet a ray-cast sphere impostor of its radius."""

    def _mapper(self, poly):
        from vtkmodules.vtkRenderingOpenGL2 import vtkOpenGLSphereMapper
        m = vtkOpenGLSphereMapper()
        m.SetInputData(poly)
        m.SetScaleArray("radius")
        m.ScalarVisibilityOff()
        return m


class VTKGaussianBackend(_VTKPeer):
    """vtkPointGaussianMapper with ParaView's "Sphere" splat: a shaded disc of the radius."""

    def _mapper(self, poly):
        _, _, rc = _vtk()
        m = rc.vtkPointGaussianMapper()
        m.SetInputData(poly)
        m.SetScaleArray("radius")
        m.SetScaleFactor(1.0)
        m.SetSplatShaderCode(SPHERE_SPLAT)
        m.EmissiveOff()
        m.ScalarVisibilityOff()
        return m
