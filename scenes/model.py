"""Typed, validated scene objects. Everything is checked on construction, so a Scene that
exists is renderable; a bad value raises InputError naming the field and what is allowed."""
from __future__ import annotations

import hashlib
import math
from dataclasses import dataclass, field

import numpy as np

from .errors import InputError
from . import shapes

MAX_DROPLETS = 20_000_000
MAX_RESOLUTION = 16384
# Bounds that keep every later computation finite in float32/float64 (a position of 1e300
# overflows the view transform; a radiance of 1e300 overflows the tone map).
MAX_COORD = 1e6          # metres
MAX_RADIANCE = 1e6       # any RGB radiance or irradiance
MAX_ABSORPTION = 1e6     # 1/m


# --- small validators -------------------------------------------------------------------

def _num(name, v, lo=-math.inf, hi=math.inf, lo_open=False) -> float:
    if isinstance(v, (bool, np.bool_)) or not isinstance(v, (int, float, np.integer,
                                                              np.floating)):
        raise InputError(name, f"expected a number, got {_short(v)}")
    try:
        x = float(v)
    except OverflowError:
        raise InputError(name, f"must be in [{lo:g}, {hi:g}], got an integer of "
                         f"{len(str(abs(int(v))))} digits") from None
    if not math.isfinite(x):
        raise InputError(name, f"must be finite, got {v!r}")
    if x < lo or (lo_open and x == lo) or x > hi:
        lo_s = "(" if lo_open else "["
        raise InputError(name, f"must be in {lo_s}{lo:g}, {hi:g}], got {x:g}")
    return x


def _short(v) -> str:
    """repr of a bad value, cut so an error message stays one readable line."""
    r = repr(v).replace("\n", " ")
    return r if len(r) <= 60 else r[:57] + "..."


def check_int(name, v, lo, hi) -> int:
    """An integer given as one (TOML and the CLI give ints; 9.7 or true is a mistake)."""
    if isinstance(v, (bool, np.bool_)) or not isinstance(v, (int, np.integer)):
        raise InputError(name, f"expected an integer, got {_short(v)}")
    if not lo <= v <= hi:
        shown = v if abs(v) < 10 ** 15 else f"an integer of {len(str(abs(int(v))))} digits"
        raise InputError(name, f"must be in [{lo:g}, {hi:g}], got {shown}")
    return int(v)


def _vec(name, v, n=3, lo=-math.inf, hi=math.inf) -> tuple:
    if isinstance(v, (str, bytes, dict)):
        raise InputError(name, f"expected a list of {n} numbers, got {_short(v)}")
    try:
        items = list(v)
    except TypeError:
        raise InputError(name, f"expected a list of {n} numbers, got {_short(v)}") from None
    if len(items) != n:
        raise InputError(name, f"expected {n} numbers, got {len(items)}")
    return tuple(_num(f"{name}[{i}]", x, lo, hi) for i, x in enumerate(items))


def _unit(name, v) -> tuple:
    """A non-zero direction, kept as given (so files round-trip exactly); see unit()."""
    x = _vec(name, v)
    if np.linalg.norm(x) < 1e-12:
        raise InputError(name, "must be a non-zero direction")
    return x


def unit(v) -> np.ndarray:
    x = np.asarray(v, dtype=np.float64)
    return x / np.linalg.norm(x)


def _choice(name, v, allowed) -> str:
    if v not in allowed:
        raise InputError(name, f"must be one of {', '.join(allowed)}; got {_short(v)}")
    return v


# --- scene parts ---------------------------------------------------------------------------

def check_resolution(name, res) -> tuple:
    if not (isinstance(res, (list, tuple)) and len(res) == 2
            and all(isinstance(r, (int, np.integer)) and not isinstance(r, bool) for r in res)):
        raise InputError(name, f"expected [width, height] integers, got {_short(res)}")
    w, h = res
    if not (8 <= w <= MAX_RESOLUTION and 8 <= h <= MAX_RESOLUTION):
        raise InputError(name, f"width and height must be in [8, {MAX_RESOLUTION}], got "
                         f"{_short(w)}x{_short(h)}")
    return (int(w), int(h))


@dataclass(frozen=True)
class Camera:
    position: tuple = (0.0, 1.0, 4.0)
    target: tuple = (0.0, 0.5, 0.0)
    up: tuple = (0.0, 1.0, 0.0)
    fov_y_deg: float = 40.0
    resolution: tuple = (640, 360)
    near: float = 0.05
    far: float = 100.0

    def __post_init__(self):
        s = object.__setattr__
        s(self, "position", _vec("camera.position", self.position, lo=-MAX_COORD, hi=MAX_COORD))
        s(self, "target", _vec("camera.target", self.target, lo=-MAX_COORD, hi=MAX_COORD))
        s(self, "up", _unit("camera.up", self.up))
        s(self, "fov_y_deg", _num("camera.fov_y_deg", self.fov_y_deg, 0, 170, lo_open=True))
        s(self, "resolution", check_resolution("camera.resolution", self.resolution))
        s(self, "near", _num("camera.near", self.near, 0, MAX_COORD, lo_open=True))
        s(self, "far", _num("camera.far", self.far, 0, MAX_COORD, lo_open=True))
        if self.far <= self.near:
            raise InputError("camera.far", f"must be greater than camera.near ({self.near:g})")
        fwd = np.subtract(self.target, self.position)
        if np.linalg.norm(fwd) < 1e-9:
            raise InputError("camera.target", "must differ from camera.position")
        if np.linalg.norm(np.cross(unit(fwd), unit(self.up))) < 1e-6:
            raise InputError("camera.up", "must not be parallel to the view direction")

    @property
    def aspect(self) -> float:
        return self.resolution[0] / self.resolution[1]

    def basis(self):
        """Right, up, back (camera looks along -back), float64, orthonormal."""
        back = np.subtract(self.position, self.target).astype(np.float64)
        back /= np.linalg.norm(back)
        right = np.cross(unit(self.up), back)
        right /= np.linalg.norm(right)
        up = np.cross(back, right)
        return right, up, back

    def view_matrix(self) -> np.ndarray:
        r, u, b = self.basis()
        m = np.eye(4)
        m[0, :3], m[1, :3], m[2, :3] = r, u, b
        m[:3, 3] = -m[:3, :3] @ np.asarray(self.position, dtype=np.float64)
        return m

    def projection_matrix(self) -> np.ndarray:
        """OpenGL perspective, vertical fov; sx = f/aspect, sy = f."""
        f = 1.0 / math.tan(math.radians(self.fov_y_deg) / 2)
        n, fa = self.near, self.far
        p = np.zeros((4, 4))
        p[0, 0] = f / self.aspect
        p[1, 1] = f
        p[2, 2] = (fa + n) / (n - fa)
        p[2, 3] = 2 * fa * n / (n - fa)
        p[3, 2] = -1.0
        return p

    def to_view(self, points: np.ndarray) -> np.ndarray:
        """World points (N,3) -> view space (float64; the camera looks along -z)."""
        v = self.view_matrix()
        return np.asarray(points, np.float64) @ v[:3, :3].T + v[:3, 3]

    @property
    def px_scale(self) -> float:
        """Output pixels per unit tangent of the view angle, 0.5 * max(sx*w, sy*h): a sphere
        of radius R at effective distance d spans R / d * px_scale pixels."""
        p = self.projection_matrix()
        w, h = self.resolution
        return 0.5 * max(p[0, 0] * w, p[1, 1] * h)

    def project(self, points: np.ndarray) -> np.ndarray:
        """World points (N,3) -> pixel coordinates (N,2), origin top-left, y down, pixel
        centres at half-integers; plus view depth (N,) as the third column."""
        pv = self.to_view(points)
        f = 1.0 / math.tan(math.radians(self.fov_y_deg) / 2)
        w, h = self.resolution
        z = -pv[:, 2]
        x_ndc = pv[:, 0] * f / self.aspect / z
        y_ndc = pv[:, 1] * f / z
        return np.stack([(x_ndc + 1) * w / 2, (1 - y_ndc) * h / 2, z], axis=1)

    def pixel_rays(self, px: np.ndarray, py: np.ndarray):
        """Unit world-space ray directions through pixel coordinates (origin top-left)."""
        r, u, b = self.basis()
        w, h = self.resolution
        t = math.tan(math.radians(self.fov_y_deg) / 2)
        x = (2 * np.asarray(px, np.float64) / w - 1) * t * self.aspect
        y = (1 - 2 * np.asarray(py, np.float64) / h) * t
        d = x[..., None] * r + y[..., None] * u - b
        return d / np.linalg.norm(d, axis=-1, keepdims=True)


@dataclass(frozen=True)
class Sun:
    direction: tuple = (0.3, -0.8, -0.5)   # direction the light travels
    irradiance: tuple = (3.0, 2.9, 2.7)    # RGB, W/m^2-like units, on a plane facing the sun
    # the sun's disc (GL's sun_model = paper: a delta light). 0.1-2 deg changed neither the
    # GT's noise nor its GL agreement measurably (dropbench knobs, with the paper's GL sun);
    # 0.5 needs half the map width of 0.27
    angular_radius_deg: float = 0.5

    def __post_init__(self):
        s = object.__setattr__
        s(self, "direction", _unit("sun.direction", self.direction))
        s(self, "irradiance", _vec("sun.irradiance", self.irradiance, lo=0, hi=MAX_RADIANCE))
        s(self, "angular_radius_deg", _num("sun.angular_radius_deg", self.angular_radius_deg,
                                           0, 20, lo_open=True))


@dataclass(frozen=True)
class Environment:
    """Procedural sky and ground (see environment.py). type 'none' means black."""
    type: str = "sky"
    zenith: tuple = (0.25, 0.45, 0.9)
    horizon: tuple = (0.85, 0.9, 1.0)
    ground: tuple = (0.3, 0.27, 0.22)
    intensity: float = 1.0

    def __post_init__(self):
        s = object.__setattr__
        s(self, "type", _choice("environment.type", self.type, ("sky", "none")))
        for name in ("zenith", "horizon", "ground"):
            s(self, name, _vec(f"environment.{name}", getattr(self, name), lo=0,
                               hi=MAX_RADIANCE))
        s(self, "intensity", _num("environment.intensity", self.intensity, 0, MAX_RADIANCE))


@dataclass(frozen=True)
class Material:
    ior: float = 1.333
    absorption: tuple = (20.0, 6.0, 3.0)   # chi, 1/m, Bouguer-Lambert, per RGB channel
    # GGX alpha (Cook-Torrance and roughdielectric). Chosen with `dropbench knobs`: above
    # 0.02 the GT gets noisier and GL brighter than it; 0.01 keeps the mean-radiance gap within
    # 2 % on both a resolved droplet and tire spray (see README, variance knobs)
    roughness: float = 0.01
    diffuse_weight: float = 0.0            # the paper's Lambert term; 0 = clear droplet

    def __post_init__(self):
        s = object.__setattr__
        s(self, "ior", _num("material.ior", self.ior, 1.0001, 3.0))
        s(self, "absorption", _vec("material.absorption", self.absorption, lo=0,
                                            hi=MAX_ABSORPTION))
        s(self, "roughness", _num("material.roughness", self.roughness, 0.001, 1.0))
        s(self, "diffuse_weight", _num("material.diffuse_weight", self.diffuse_weight, 0, 1))


@dataclass(frozen=True)
class Checker:
    """Unlit checker texture: radiance colours a and b, cells across u and v."""
    a: tuple = (0.6, 0.6, 0.6)
    b: tuple = (0.2, 0.2, 0.2)
    cells: tuple = (8, 8)

    def __post_init__(self):
        s = object.__setattr__
        s(self, "a", _vec("texture.a", self.a, lo=0, hi=MAX_RADIANCE))
        s(self, "b", _vec("texture.b", self.b, lo=0, hi=MAX_RADIANCE))
        if isinstance(self.cells, (str, bytes, dict)) or not hasattr(self.cells, "__len__") \
                or len(self.cells) != 2:
            raise InputError("texture.cells", f"expected [u, v] integers, got {_short(self.cells)}")
        s(self, "cells", tuple(check_int(f"texture.cells[{i}]", c, 1, 4096)
                               for i, c in enumerate(self.cells)))

    def bake(self, size: int = 256) -> np.ndarray:
        """H x W x 3 float32; row 0 is v = 0. Sampled with nearest filtering by every backend."""
        u = (np.arange(size) + 0.5) / size
        iu = np.floor(u * self.cells[0]).astype(int)
        iv = np.floor(u * self.cells[1]).astype(int)
        odd = (iv[:, None] + iu[None, :]) % 2 == 1
        return np.where(odd[..., None], np.float32(self.b), np.float32(self.a)).astype(np.float32)


def _texture(name, t):
    if isinstance(t, Checker):
        return t
    if isinstance(t, dict):
        unknown = sorted(set(t) - {"a", "b", "cells"})
        if unknown:
            raise InputError(f"{name}.{unknown[0]}", "unknown texture key; allowed: a, b, cells")
        return Checker(**t)
    raise InputError(name, f"expected a checker texture table {{a, b, cells}}, got "
                     f"{_short(t)}")


@dataclass(frozen=True)
class Plane:
    center: tuple
    normal: tuple
    size: tuple            # extent along the plane's u and v axes
    texture: Checker = field(default_factory=Checker)
    kind = "plane"

    def __post_init__(self):
        s = object.__setattr__
        s(self, "center", _vec("plane.center", self.center, lo=-MAX_COORD, hi=MAX_COORD))
        s(self, "normal", _unit("plane.normal", self.normal))
        s(self, "size", _vec("plane.size", self.size, n=2, lo=1e-6, hi=MAX_COORD))
        s(self, "texture", _texture("plane.texture", self.texture))

    def mesh(self):
        return shapes.plane_mesh(self.center, unit(self.normal), self.size)


@dataclass(frozen=True)
class Box:
    center: tuple
    size: tuple            # full extents along x, y, z (axis aligned)
    texture: Checker = field(default_factory=Checker)
    kind = "box"

    def __post_init__(self):
        s = object.__setattr__
        s(self, "center", _vec("box.center", self.center, lo=-MAX_COORD, hi=MAX_COORD))
        s(self, "size", _vec("box.size", self.size, lo=1e-6, hi=MAX_COORD))
        s(self, "texture", _texture("box.texture", self.texture))

    def mesh(self):
        return shapes.box_mesh(self.center, self.size)


@dataclass(frozen=True)
class Cylinder:
    center: tuple
    axis: tuple
    radius: float
    length: float
    texture: Checker = field(default_factory=Checker)
    segments: int = 96     # mesh facets around; both renderers draw the same mesh
    kind = "cylinder"

    def __post_init__(self):
        s = object.__setattr__
        s(self, "center", _vec("cylinder.center", self.center, lo=-MAX_COORD, hi=MAX_COORD))
        s(self, "axis", _unit("cylinder.axis", self.axis))
        s(self, "radius", _num("cylinder.radius", self.radius, 0, MAX_COORD, lo_open=True))
        s(self, "length", _num("cylinder.length", self.length, 0, MAX_COORD, lo_open=True))
        s(self, "texture", _texture("cylinder.texture", self.texture))
        s(self, "segments", check_int("cylinder.segments", self.segments, 8, 4096))

    def mesh(self):
        return shapes.cylinder_mesh(self.center, unit(self.axis), self.radius, self.length,
                                    self.segments)


OCCLUDER_TYPES = {"plane": Plane, "box": Box, "cylinder": Cylinder}


def _real_array(name, a) -> np.ndarray:
    try:
        a = np.asarray(a)
    except (ValueError, TypeError) as e:        # ragged lists
        raise InputError(name, f"expected a numeric array ({e})") from None
    if a.dtype == bool or not (np.issubdtype(a.dtype, np.integer)
                               or np.issubdtype(a.dtype, np.floating)):
        raise InputError(name, f"expected real numbers, got an array of {a.dtype}")
    return a


class Droplets:
    """Centres (N,3) and radii (N,) as float32, read-only."""

    def __init__(self, centers, radii):
        c = _real_array("droplets.centers", centers)
        r = _real_array("droplets.radii", radii)
        if c.ndim != 2 or c.shape[1] != 3:
            raise InputError("droplets.centers", f"expected an N x 3 array, got shape {c.shape}")
        if r.shape != (c.shape[0],):
            raise InputError("droplets.radii", f"expected {c.shape[0]} radii, got shape {r.shape}")
        if c.shape[0] > MAX_DROPLETS:
            raise InputError("droplets", f"at most {MAX_DROPLETS} droplets, got {c.shape[0]}")
        c = np.ascontiguousarray(c, dtype=np.float32)
        r = np.ascontiguousarray(r, dtype=np.float32)
        good = (np.abs(c) <= MAX_COORD).all(axis=1)      # False for NaN too
        if not good.all():
            raise InputError("droplets.centers", f"must be finite and within +-{MAX_COORD:g} m "
                             f"(first bad index {int(np.argmin(good))})")
        good = (r > 0) & (r <= MAX_COORD)
        if not good.all():
            bad = int(np.argmin(good))
            raise InputError("droplets.radii", f"must be finite and in (0, {MAX_COORD:g}] m "
                             f"(index {bad}: {r[bad]!r})")
        c.setflags(write=False)
        r.setflags(write=False)
        self.centers, self.radii = c, r

    def __len__(self):
        return int(self.radii.shape[0])


@dataclass(frozen=True)
class Scene:
    name: str
    camera: Camera
    droplets: Droplets
    sun: Sun = field(default_factory=Sun)
    environment: Environment = field(default_factory=Environment)
    material: Material = field(default_factory=Material)
    occluders: tuple = ()
    source: dict = field(default_factory=dict)   # how the droplets were made (generator spec)

    def __post_init__(self):
        object.__setattr__(self, "occluders", tuple(self.occluders))
        d = self.droplets
        if len(d):
            gap = np.linalg.norm(d.centers.astype(np.float64) - self.camera.position, axis=1) \
                - d.radii
            if (gap <= 0).any():
                i = int(np.argmin(gap))
                raise InputError("camera.position", f"is inside droplet {i} (centre "
                                 f"{d.centers[i].tolist()}, radius {float(d.radii[i]):g}); move "
                                 "the camera or the droplet")

    @property
    def count(self) -> int:
        return len(self.droplets)

    def content_hash(self) -> str:
        """Stable id of everything that affects an image."""
        h = hashlib.sha256()
        h.update(repr((self.camera, self.sun, self.environment, self.material,
                       self.occluders)).encode())
        h.update(self.droplets.centers.tobytes())
        h.update(self.droplets.radii.tobytes())
        return h.hexdigest()[:16]

    @property
    def id(self) -> str:
        return f"{self.name}-n{self.count}-{self.content_hash()[:8]}"
