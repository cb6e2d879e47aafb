"""Seeded, vectorised droplet scene generators. Same (name, count, seed, params) -> same bytes.

Each generator returns a Scene; `GENERATORS[name](count, seed, resolution, **params)`."""
from __future__ import annotations

import numpy as np

from .errors import InputError
from .model import (MAX_DROPLETS, Box, Camera, Checker, Cylinder, Droplets, Material, Plane,
                    Scene, Sun, check_int, _num, _short, check_resolution, unit)
from . import vof as vofmod

DEFAULT_RESOLUTION = (640, 360)
GROUND_TEX = Checker(a=(0.35, 0.33, 0.3), b=(0.18, 0.17, 0.16), cells=(24, 24))


def _lognormal(rng, n, median, sigma, lo, hi):
    return np.clip(median * np.exp(sigma * rng.standard_normal(n)), lo, hi)


def _fill(n, rng, draw, keep):
    """Draw candidate batches until n survive `keep`; deterministic for a given rng."""
    parts, got = [], 0
    for _ in range(100):
        if got >= n:
            break
        c, r = draw(int((n - got) * 1.3) + 16)
        m = keep(c, r)
        parts.append((c[m], r[m]))
        got += int(m.sum())
    if got < n:
        raise InputError("particles", f"could not place {n} droplets in this scene; ask for "
                         "fewer or change the generator's params")
    c = np.concatenate([p[0] for p in parts])[:n]
    r = np.concatenate([p[1] for p in parts])[:n]
    return c, r


def _outside_box(c, r, box: Box):
    d = np.abs(c - np.asarray(box.center)) - np.asarray(box.size) / 2
    return (d > r[:, None]).any(axis=1)


def _outside_cylinder(c, r, cyl: Cylinder):
    a = unit(cyl.axis)
    rel = c - np.asarray(cyl.center)
    along = rel @ a
    radial = np.linalg.norm(rel - along[:, None] * a, axis=1)
    return (radial > cyl.radius + r) | (np.abs(along) > cyl.length / 2 + r)


def _params(name, params, allowed, hi=None):
    """Given params over the defaults `allowed`; a number must be finite, > 0 and at most
    hi.get(key, 1e6); a string stays a string."""
    for k, v in params.items():
        field = f"droplets.params.{k}"
        if k not in allowed:
            raise InputError(field, f"unknown parameter for '{name}'; allowed: "
                             f"{', '.join(allowed)}")
        if isinstance(allowed[k], str):
            if not isinstance(v, str):
                raise InputError(field, f"expected a string, got {_short(v)}")
            continue
        top = (hi or {}).get(k, 1e6)
        x = _num(field, v, 0, top, lo_open=True)
        params = {**params, k: x}
    return {**allowed, **params}


# --- tire spray: the paper's test case --------------------------------------------------

def tire_spray(count, seed, resolution=DEFAULT_RESOLUTION, **params):
    p = _params("tire-spray", params, {"speed": 12.0, "radius_mm": 4.0, "sigma": 0.45,
                                       "max_age": 0.2})
    rng = np.random.default_rng(seed)
    R = 0.33
    tire = Cylinder(center=(0.0, R, 0.0), axis=(1, 0, 0), radius=R, length=0.22,
                    texture=Checker(a=(0.08, 0.08, 0.09), b=(0.16, 0.16, 0.17), cells=(36, 3)))
    # the body sits over the wheel (a fender), so spray cannot rise through it
    body = Box(center=(0.6, 0.98, 0.3), size=(1.6, 0.7, 4.2),
               texture=Checker(a=(0.55, 0.08, 0.06), b=(0.45, 0.06, 0.05), cells=(6, 4)))
    ground = Plane(center=(0, 0, 1.0), normal=(0, 1, 0), size=(14, 14), texture=GROUND_TEX)
    V, g = p["speed"], np.array([0.0, -9.81, 0.0])
    air = np.array([0.0, 0.0, V])                       # car frame: the air streams backwards

    def draw(m):
        r = _lognormal(rng, m, p["radius_mm"] * 1e-3, p["sigma"], 0.3e-3, 0.03)
        tread = rng.random(m) < 0.7
        # tread: leave the rolling tyre tangentially, mostly from the rear quadrant
        th = np.where(tread, rng.uniform(0.15, 2.4, m), rng.uniform(-0.05, 0.1, m))
        x0 = rng.uniform(-0.11, 0.11, m)
        p0 = np.stack([x0, R - (R + r) * np.cos(th), (R + r) * np.sin(th)], 1)
        k = rng.uniform(0.55, 1.05, m)
        v0 = V * k[:, None] * np.stack([np.zeros(m), np.sin(th), np.cos(th)], 1)
        # contact patch: a bow wave thrown sideways and back, low and fast
        side = np.sign(x0 + 1e-9) * rng.uniform(0.2, 0.6, m)
        bow = V * np.stack([side, rng.uniform(0.08, 0.3, m), rng.uniform(0.3, 0.8, m)], 1)
        v0 = np.where(tread[:, None], v0, bow)
        v0[:, 0] += V * 0.08 * rng.standard_normal(m)
        # Stokes-like drag toward the air speed, time constant grows with r^2 (closed form)
        tau = np.clip(0.12 * (r / 2e-3) ** 2, 0.02, 1.0)[:, None]
        t = rng.uniform(0, p["max_age"], m)[:, None]
        e = 1 - np.exp(-t / tau)
        pos = p0 + air * t + (v0 - air) * tau * e + g * tau * (t - tau * e)
        return pos, r

    lo = np.asarray(body.center) - np.asarray(body.size) / 2
    hi = np.asarray(body.center) + np.asarray(body.size) / 2

    def keep(c, r):
        under_body = ((c[:, 0] > lo[0]) & (c[:, 0] < hi[0]) & (c[:, 2] > lo[2])
                      & (c[:, 2] < hi[2]))
        return ((c[:, 1] > r) & _outside_cylinder(c, r, tire) & _outside_box(c, r, body)
                & ~(under_body & (c[:, 1] > lo[1] - r)) & (np.abs(c[:, 0]) < 3) & (c[:, 2] < 5))

    c, r = _fill(count, rng, draw, keep)
    cam = Camera(position=(-1.8, 0.8, -2.0), target=(0.0, 0.35, 0.55), fov_y_deg=40,
                 resolution=resolution, near=0.05, far=60)
    return Scene("tire-spray", cam, Droplets(c, r), sun=Sun(direction=(0.35, -0.75, -0.55)),
                 occluders=(ground, tire, body))


# --- rain: falling drops around an occluder -------------------------------------------

def rain(count, seed, resolution=DEFAULT_RESOLUTION, **params):
    p = _params("rain", params, {"radius_mm": 5.0, "sigma": 0.35})
    rng = np.random.default_rng(seed)
    block = Box(center=(0, 0.6, 0), size=(1.2, 1.2, 1.2),
                texture=Checker(a=(0.7, 0.7, 0.72), b=(0.3, 0.3, 0.35), cells=(4, 4)))
    ground = Plane(center=(0, 0, 0), normal=(0, 1, 0), size=(20, 20), texture=GROUND_TEX)

    def draw(m):
        c = np.stack([rng.uniform(-2.5, 2.5, m), rng.uniform(0, 3.5, m),
                      rng.uniform(-2.5, 2.5, m)], 1)
        return c, _lognormal(rng, m, p["radius_mm"] * 1e-3, p["sigma"], 0.5e-3, 0.02)

    def keep(c, r):
        return (c[:, 1] > r) & _outside_box(c, r, block) & \
            (np.linalg.norm(c - [0, 1.4, 6.0], axis=1) > r + 0.3)

    c, r = _fill(count, rng, draw, keep)
    cam = Camera(position=(0, 1.4, 6.0), target=(0, 0.9, 0), fov_y_deg=45,
                 resolution=resolution, near=0.05, far=80)
    return Scene("rain", cam, Droplets(c, r), occluders=(ground, block))


# --- cloud: uniform in a box, the plain scaling case -----------------------------------

def cloud(count, seed, resolution=DEFAULT_RESOLUTION, **params):
    p = _params("cloud", params, {"radius_mm": 6.0, "sigma": 0.3, "extent": 1.0})
    rng = np.random.default_rng(seed)
    e = p["extent"]
    c = rng.uniform(-e, e, (count, 3)) + np.array([0, 1.2, 0])
    r = _lognormal(rng, count, p["radius_mm"] * 1e-3, p["sigma"], 0.5e-3, 0.05)
    cam = Camera(position=(0, 1.2, 2 * e + 2.2), target=(0, 1.2, 0), fov_y_deg=45,
                 resolution=resolution, near=0.05, far=50)
    return Scene("cloud", cam, Droplets(c, r))


# --- vof: droplets found in a synthetic VoF field --------------------------------------

def vof(count, seed, resolution=DEFAULT_RESOLUTION, **params):
    p = _params("vof", params, {"threshold": 0.05}, hi={"threshold": 0.999})
    rng = np.random.default_rng(seed)
    grid, field = vofmod.synthetic_field(count, rng, p["threshold"])
    c, r = vofmod.droplets_from_vof(grid, field, p["threshold"])
    pool = Box(center=(0, 0.09, 0), size=(2, 0.18, 2),
               texture=Checker(a=(0.1, 0.25, 0.45), b=(0.08, 0.2, 0.38), cells=(8, 8)))
    cam = Camera(position=(0.0, 1.6, 3.2), target=(0, 0.7, 0), fov_y_deg=45,
                 resolution=resolution, near=0.05, far=50)
    return Scene("vof", cam, Droplets(c, r), occluders=(pool,))


# --- hard cases: small scenes that stress renderers ---------------------------------------

HARD_CASES = ("close-corner", "subpixel-far", "crossing", "grazing-sun", "ior-low", "ior-high",
              "near-plane")


def hard_cases(count, seed, resolution=DEFAULT_RESOLUTION, **params):
    p = _params("hard-cases", params, {"case": "close-corner"})
    case = p["case"]
    if case not in HARD_CASES:
        raise InputError("droplets.params.case", f"must be one of {', '.join(HARD_CASES)}; "
                         f"got {case!r}")
    rng = np.random.default_rng(seed)
    ground = Plane(center=(0, 0, 0), normal=(0, 1, 0), size=(30, 30), texture=GROUND_TEX)
    cam = Camera(position=(0, 1.0, 3.0), target=(0, 0.8, 0), fov_y_deg=40,
                 resolution=resolution, near=0.05, far=100)
    sun, mat, occ = Sun(), Material(), (ground,)
    n = max(1, count)
    if case == "close-corner":
        # one big droplet near the top-left corner, 0.45 m from the eye: strong perspective
        d = cam.pixel_rays(np.array([0.09 * resolution[0]]), np.array([0.12 * resolution[1]]))[0]
        c = np.asarray(cam.position) + 0.45 * d
        centers, radii = c[None], np.array([0.08])
    elif case == "subpixel-far":
        centers = np.stack([rng.uniform(-15, 15, n), rng.uniform(0.5, 6, n),
                            rng.uniform(-60, -25, n)], 1)
        radii = rng.uniform(0.3e-3, 1.5e-3, n)
    elif case == "crossing":
        box = Box(center=(0, 0.5, 0), size=(1, 1, 1))
        occ = (ground, box)
        u = rng.uniform(-0.45, 0.45, (n, 2))
        radii = rng.uniform(0.02, 0.06, n)
        off = rng.uniform(-1, 1, n) * radii * 0.9          # centre within r of the +z face
        centers = np.stack([u[:, 0], 0.5 + u[:, 1], 0.5 + off], 1)
    elif case == "grazing-sun":
        f = np.subtract(cam.target, cam.position)
        f /= np.linalg.norm(f)
        side = np.cross(f, [0, 1, 0])
        sun = Sun(direction=tuple(side / np.linalg.norm(side) + [0, -0.02, 0]))
        centers = np.stack([rng.uniform(-0.6, 0.6, n), rng.uniform(0.5, 1.1, n),
                            rng.uniform(-0.4, 0.4, n)], 1)
        radii = rng.uniform(0.03, 0.08, n)
    elif case in ("ior-low", "ior-high"):
        mat = Material(ior=1.01 if case == "ior-low" else 2.5)
        centers = np.stack([rng.uniform(-0.6, 0.6, n), rng.uniform(0.5, 1.1, n),
                            rng.uniform(-0.4, 0.4, n)], 1)
        radii = rng.uniform(0.03, 0.08, n)
    else:  # near-plane: surface 4 cm from the eye, so the near plane (5 cm) cuts its cap
        d = cam.pixel_rays(np.array([0.5 * resolution[0]]), np.array([0.6 * resolution[1]]))[0]
        radii = np.array([0.1])
        centers = (np.asarray(cam.position) + d * 0.14)[None]
    return Scene(f"hard-cases:{case}", cam, Droplets(centers, radii), sun=sun, material=mat,
                 occluders=occ)


GENERATORS = {"tire-spray": tire_spray, "rain": rain, "cloud": cloud, "vof": vof,
              "hard-cases": hard_cases}
DEFAULT_COUNTS = {"tire-spray": 10_000, "rain": 10_000, "cloud": 10_000, "vof": 2_000,
                  "hard-cases": 40}


# Peak bytes per requested droplet while generating (measured at 10^6: tire spray 0.28 GiB,
# rain and cloud 0.12 GiB; vof at 2*10^5: 0.58 GiB), with a margin, so a count the machine
# cannot hold is refused with the figure instead of dying of MemoryError half-way.
BYTES_PER_DROPLET = {"tire-spray": 450, "rain": 250, "cloud": 250, "vof": 4500,
                     "hard-cases": 250}


def _available_bytes() -> int | None:
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    return None


def check_count(name, count, field="--particles") -> int:
    """A droplet count this machine can generate, or InputError with the figure."""
    n = check_int(field, count, 1, MAX_DROPLETS)
    need = n * BYTES_PER_DROPLET[name]
    avail = _available_bytes()
    if avail is not None and need > 0.8 * avail:
        raise InputError(field, f"{n} droplets of '{name}' need about {need / 2**30:.1f} GiB to "
                         f"generate, more than the {avail / 2**30:.1f} GiB available; ask for "
                         "fewer")
    return n


def generate(name, count=None, seed=0, resolution=None, params=None, field=None) -> Scene:
    """field: where the values came from, for error messages: None = the CLI (--particles,
    --seed), 'droplets' = a scene file's [droplets] table."""
    f_count, f_seed, f_name = (("droplets.count", "droplets.seed", "droplets.generator")
                               if field else ("--particles", "--seed", "scene"))
    if not isinstance(name, str) or name not in GENERATORS:
        raise InputError(f_name, f"unknown preset {_short(name)}; choose one of "
                         f"{', '.join(GENERATORS)} (or a .toml scene file)")
    count = check_count(name, DEFAULT_COUNTS[name] if count is None else count, f_count)
    seed = check_int(f_seed, seed, 0, 2**63 - 1)
    res = check_resolution("--resolution" if field is None else "camera.resolution",
                           tuple(resolution)) if resolution else DEFAULT_RESOLUTION
    if not isinstance(params or {}, dict):
        raise InputError("droplets.params", f"expected a table, got {_short(params)}")
    scene = GENERATORS[name](count, seed, res, **(params or {}))
    source = {"generator": name, "count": count, "seed": seed, "params": dict(params or {})}
    object.__setattr__(scene, "source", source)
    return scene
