"""Light between droplets (interdroplet = medium) on the GL device: the grid holds the small
droplets' cross-sections; the sun reaching a droplet is dimmed by exp(-optical depth) of the
droplets toward it; rays leaving a droplet into a dense cloud see what a droplet of that cloud
looks like (float64: tests/reference_model.disc_average), per pixel and per droplet; the
hard cases stay finite."""
import numpy as np
import pytest

from backends.gl.medium import R_MAX_CELLS, cells_for, grid
from backends.gl_impostor import GLImpostorBackend
from backends.gl_tess import GLTessBackend
from scenes import Camera, Droplets, Environment, Material, Scene, Sun
from scenes.generators import HARD_CASES, generate
from harness.regress.numerics import ref_fresnel
from tests.gl_helpers import render
from tests.reference_model import Model, disc_average

BACKENDS = [GLImpostorBackend, GLTessBackend]
PROBE_R = 0.35


def _lattice(center, half, spacing):
    """Droplet centres on an axis-aligned lattice filling center +- half."""
    axes = [np.arange(c - h, c + h + 1e-9, spacing) for c, h in zip(center, half)]
    return np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)


def _scene(cloud, r, sun=None, env="sky"):
    """A droplet of radius PROBE_R (~95 px, seen almost orthographically) at the origin and
    a lattice cloud of droplets of radius r."""
    cam = Camera(position=(0, 0, 12), target=(0, 0, 0), resolution=(240, 240), fov_y_deg=3.5)
    centres = np.vstack([[(0.0, 0.0, 0.0)], cloud])
    radii = np.r_[PROBE_R, np.full(len(cloud), r)]
    return Scene("medium", cam, Droplets(centres, radii),
                 material=Material(absorption=(0, 0, 0)),
                 sun=sun or Sun(irradiance=(0, 0, 0)), environment=Environment(type=env))


def _grid(scene):
    d = scene.droplets
    sigma, lo, h, r_max = grid(d.centers, d.radii, cells_for(scene.count))
    return sigma.astype(np.float64), lo, h, r_max


def _walk(g, o, d):
    """float64: the exact integral of the grid's cell-constant sigma from o along d."""
    sigma, lo, h, _ = g
    o, d = np.asarray(o, np.float64), np.asarray(d, np.float64)
    n = np.array(sigma.shape[::-1])
    with np.errstate(divide="ignore", invalid="ignore"):
        t0, t1 = (lo - o) / d, (lo + h * n - o) / d
    a, b = max(np.nanmax(np.minimum(t0, t1)), 0.0), np.nanmin(np.maximum(t0, t1))
    if b <= a:
        return 0.0
    ts = [a, b]
    for ax in range(3):
        if d[ax] != 0:
            t = (lo[ax] + h * np.arange(n[ax] + 1) - o[ax]) / d[ax]
            ts += list(t[(t > a) & (t < b)])
    ts = np.sort(ts)
    q = np.clip(np.floor((o + 0.5 * (ts[:-1] + ts[1:])[:, None] * d - lo) / h).astype(int),
                0, n - 1)
    return float((sigma[q[:, 2], q[:, 1], q[:, 0]] * np.diff(ts)).sum())


DIRS = np.array([(1, 0, 0), (-1, 0, 0), (0, 1, 0), (0, -1, 0), (0, 0, 1), (0, 0, -1)] +
                [(x, y, z) for x in (1, -1) for y in (1, -1) for z in (1, -1)], np.float64)
DIRS /= np.linalg.norm(DIRS, axis=1, keepdims=True)


def _field(scene, met, x, local=None):
    """float64 of what shaders/medium_light.comp bakes, read at x as the shader does (linear
    between cell centres): (a S, <T>, the sun's transmittance); clear droplets: a = 1.
    local(c, dirs): what the local scene adds to the droplets met from cell centre c."""
    g = _grid(scene)
    _, lo, h, _ = g
    u = (np.asarray(x, np.float64) - lo) / h - 0.5
    k0 = np.floor(u).astype(int)
    f = u - k0
    out = np.zeros(5)
    for corner in np.ndindex(2, 2, 2):
        c = lo + (k0 + corner + 0.5) * h
        T = np.exp(-np.array([_walk(g, c, d) for d in DIRS]))
        L = met(DIRS) + (local(c, DIRS) if local is not None else 0.0)
        S = (T[:, None] * L).mean(0) / max(T.mean(), 1e-3)
        sun = np.exp(-_walk(g, c, -np.asarray(scene.sun.direction)))
        w = np.prod(np.where(corner, f, 1 - f))
        out += w * np.r_[S, T.mean(), sun]
    return out[:3], out[3], out[4]


def test_the_grid_holds_every_small_droplets_cross_section():
    rng = np.random.default_rng(3)
    c = rng.uniform(-1, 1, (5000, 3)) * (2.0, 0.5, 1.0)
    r = rng.uniform(0.001, 0.01, 5000)
    c, r = np.vstack([c, [(0, 0, 0)]]), np.r_[r, 0.4]        # one droplet is not a medium
    sigma, lo, h, r_max = grid(c, r, 32)
    assert r_max == pytest.approx(R_MAX_CELLS * h) and 0.4 > r_max > r[:-1].max()
    assert sigma.sum() * h ** 3 == pytest.approx(np.pi * (r[:-1] ** 2).sum(), rel=1e-5)
    for face in (sigma[0], sigma[-1], sigma[:, 0], sigma[:, -1], sigma[..., 0], sigma[..., -1]):
        assert not face.any()                                # empty border cells
    assert (lo + h * np.array(sigma.shape[::-1]) > c.max(0)).all() and (lo < c.min(0)).all()


@pytest.mark.gl
@pytest.mark.parametrize("backend", BACKENDS)
def test_the_sun_is_dimmed_by_the_droplets_toward_it(backend):
    # the sun travels -x; a slab of droplets far toward it (out of view, and a small solid
    # angle for the probe's rays to meet) casts the shadow
    cloud = _lattice((30.0, 0.27, -0.19), (0.5, 1.5, 1.5), 0.1)
    r = float(np.sqrt(0.1 ** 3 / np.pi))                     # pi r^2 / s^3 = 1 per length
    sc = _scene(cloud, r, sun=Sun(direction=(-1, 0, 0)), env="none")
    shadow = _field(sc, lambda d: np.zeros((len(d), 3)), (0.0, 0.0, 0.0))[2]
    assert 0.15 < shadow < 0.5                               # ~exp(-1.1): 11 layers
    none = render(sc, backend=backend)
    lit = render(sc, backend=backend, interdroplet="medium")
    disc = none.coverage > 0.99
    ratio = lit.image[disc].sum() / none.image[disc].sum()
    # what is left: rays of the probe that meet the slab see its droplets' sun (at 10, not
    # 30, away, that was 15 %)
    assert ratio == pytest.approx(shadow, rel=0.03), (ratio, shadow)


def _dense_cloud_behind():
    """A lattice cloud behind the probe, optical depth ~4 along -z and more along the
    directions 35 degrees around it (its droplets are a quarter of a cell: still a medium)."""
    cloud = _lattice((0.13, -0.21, -1.5), (2.5, 2.5, 0.5), 0.1)
    r = float(np.sqrt(4 * 0.1 ** 3 / np.pi))
    sc = _scene(cloud, r)
    assert r <= _grid(sc)[3]
    return sc, r


def _met(scene, r):
    """float64: d -> what a droplet of radius r sends along d (its disc average), a table
    over the polar angle (the environment depends on elevation only)."""
    model = Model(scene, composite="opaque")
    pol = np.linspace(0, np.pi, 65)
    vals = np.array([disc_average(model, (np.sin(p), np.cos(p), 0.0), r, 64, 64)[0]
                     for p in pol])

    def met(d):
        p = np.arccos(np.clip(d[..., 1], -1, 1))
        return np.stack([np.interp(p, pol, vals[:, c]) for c in range(3)], -1)
    return model, met


@pytest.fixture(scope="module")
def dense():
    """The dense cloud behind the probe and its float64 references (computed once)."""
    sc, r = _dense_cloud_behind()
    model, met = _met(sc, r)
    aS, T, _ = _field(sc, met, (0.0, 0.0, 0.0))
    return sc, model, met, aS, T


@pytest.mark.gl
@pytest.mark.parametrize("backend", BACKENDS)
def test_refracted_rays_into_a_dense_cloud_see_its_droplets(backend, dense):
    sc, model, met, aS, T = dense
    back = np.array([[0.0, 0.0, -1.0]])
    seen = T * met(back) + (1 - T) * aS                      # a droplet met along -z
    tv = ref_fresnel(1.0, sc.material.ior)[0]
    # the centre pixels: the view ray refracts straight through; its reflection goes back
    # toward the camera, where there are no droplets
    t_ray = np.exp(-_walk(_grid(sc), (0.0, 0.0, -PROBE_R), back[0]))
    want = tv * tv * (1 - t_ray) * (seen - model.env_rad(back))[0]
    c = slice(117, 123)
    got = (render(sc, backend=backend, interdroplet="medium").image[c, c, :3].mean((0, 1)) -
           render(sc, backend=backend).image[c, c, :3].mean((0, 1)))
    assert np.abs(want).max() > 0.05                         # the cloud looks unlike the sky
    assert np.abs(got - want).max() < 0.02 * np.abs(want).max(), (got, want)


def _disc_T2(eta):
    """float64: a clear droplet's disc average of T^2 (what it refracts through from behind,
    weight 2 mu dmu)."""
    x, w = np.polynomial.legendre.leggauss(200)
    mu = 0.5 * (x + 1)
    return float(np.sum(w * mu * ref_fresnel(mu, eta)[0] ** 2))


def _red_wall_behind(dense):
    """The dense cloud with a red wall behind it (z = -2.5), and float64 of what the local
    scene adds to a droplet met from c along each of dirs: the disc's T^2 times the wall less
    the sky, where the ray meets the wall. Returns (scene, model, met, red, T^2, local)."""
    import dataclasses as dc
    from scenes.model import Checker, Plane
    sc0, model, met, _, _ = dense
    red = np.array([0.9, 0.05, 0.05])
    wall = Plane(center=(0, 0, -2.5), normal=(0, 0, 1), size=(12, 12),
                 texture=Checker(a=tuple(red), b=tuple(red), cells=(1, 1)))
    sc = dc.replace(sc0, occluders=(wall,))
    t2 = _disc_T2(sc.material.ior)

    def local(c, dirs):
        t = (-2.5 - c[2]) / np.where(dirs[:, 2] < 0, dirs[:, 2], -1e-30)
        hit = (dirs[:, 2] < 0) & np.all(np.abs((c + t[:, None] * dirs)[:, :2]) <= 6, axis=1)
        return np.where(hit[:, None], t2 * (red - model.env_rad(dirs)), 0.0)
    return sc, model, met, red, t2, local


@pytest.mark.gl
@pytest.mark.parametrize("backend", BACKENDS)
def test_droplets_met_refract_the_occluder_beyond_them(backend, dense):
    """With local_env = trace, a droplet met (and the cloud's light) refracts what lies beyond
    it along the ray instead of the sky there: a red wall behind the dense cloud, against
    float64 (the disc's T^2 times the wall less the sky, per ray and per baked direction)."""
    sc, model, met, red, t2, local = _red_wall_behind(dense)
    aS, T, _ = _field(sc, met, (0.0, 0.0, 0.0), local)
    back = np.array([[0.0, 0.0, -1.0]])
    seen = T * (met(back) + t2 * (red - model.env_rad(back))) + (1 - T) * aS
    tv = ref_fresnel(1.0, sc.material.ior)[0]
    t_ray = np.exp(-_walk(_grid(sc), (0.0, 0.0, -PROBE_R), back[0]))
    want = tv * tv * (1 - t_ray) * (seen - red)[0]
    c = slice(117, 123)
    got = (render(sc, backend=backend, interdroplet="medium", local_env="trace",
                  shade_lod_px=0).image[c, c, :3].mean((0, 1)) -
           render(sc, backend=backend, local_env="trace", shade_lod_px=0)
           .image[c, c, :3].mean((0, 1)))
    # the wall changes what the cloud looks like (the sky-lit droplets would be bluer)
    sky_lit = tv * tv * (1 - t_ray) * ((T * met(back) + (1 - T) * _field(sc, met, (0, 0, 0))[0])
                                       - red)[0]
    assert np.abs(want - sky_lit).max() > 0.05
    assert np.abs(got - want).max() < 0.02 * np.abs(want).max(), (got, want, sky_lit)


@pytest.mark.gl
def test_the_clouds_light_sees_the_occluder_beyond_it(dense):
    """The baked cloud light with local_env = trace: at a cell by the cloud's back face, the
    droplets met toward the red wall refract it (float64 of the bake at that cell centre)."""
    sc, model, met, red, t2, local = _red_wall_behind(dense)
    _, lo, h, _ = _grid(sc)
    b = GLImpostorBackend()
    b.prepare(sc, b.settings({"interdroplet": "medium", "local_env": "trace",
                              "shade_lod_px": 0}))
    try:
        nx, ny, nz = b.medium.light.size
        light = np.frombuffer(b.medium.light.read(), np.float32).reshape(nz, ny, nx, 4)
    finally:
        b.close()
    k = np.array([nx // 2, ny // 2, int((-1.95 - lo[2]) / h)])   # by the back face
    x = lo + (k + 0.5) * h
    with_wall = _field(sc, met, x, local)[0]
    sky_only = _field(sc, met, x)[0]
    got = light[k[2], k[1], k[0], :3]
    assert np.abs(with_wall - sky_only).max() > 0.05
    assert np.abs(got - with_wall).max() < 0.02 * np.abs(with_wall).max(), (got, with_wall,
                                                                           sky_only)


@pytest.mark.gl
@pytest.mark.parametrize("backend", BACKENDS)
def test_a_droplet_shaded_once_inside_a_dense_cloud_is_one_that_sees_droplets(backend, dense):
    # per droplet (shade_lod_px), the fraction of rays meeting droplets sees them all around
    # (the medium's tables): nearly every ray here meets one
    sc, model, met, aS, T = dense

    class SeesDroplets(Model):
        def env_rad(self, d):
            return met(d)
    v = np.array([0.0, 0.0, -1.0])
    e1, e2 = np.array([1.0, 0, 0]), np.array([0, 1.0, 0])
    c35, s35 = np.cos(np.radians(35)), np.sin(np.radians(35))
    t_fwd = np.mean([np.exp(-_walk(_grid(sc), (0, 0, 0), d)) for d in
                     (v, c35 * v + s35 * e1, c35 * v - s35 * e1, c35 * v + s35 * e2,
                      c35 * v - s35 * e2)])
    seen_all = T * disc_average(SeesDroplets(sc, composite="opaque"), v, PROBE_R)[0] + \
        (1 - T) * aS
    want = t_fwd * disc_average(model, v, PROBE_R)[0] + (1 - t_fwd) * seen_all
    fr = render(sc, backend=backend, interdroplet="medium", shade_lod_px=1000)
    got = fr.image[100:140, 100:140, :3].mean((0, 1))
    assert np.abs(got - want).max() < 0.015 * want.max(), (got, want)


@pytest.mark.gl
@pytest.mark.parametrize("case", HARD_CASES)
def test_hard_cases_finite_with_the_medium(case):
    scene = generate("hard-cases", 40, 0, params={"case": case})
    for backend in BACKENDS:
        for lod in (0, 1000):                                  # per pixel, per droplet
            # per pixel with analytic coverage in the A-buffer
            more = dict(coverage="analytic", depth_order="abuffer") if lod == 0 else {}
            fr = render(scene, backend=backend, interdroplet="medium", shade_lod_px=lod,
                        local_env="probe+screen", composite="transmit", probe_size=32, **more)
            assert np.isfinite(fr.image).all() and fr.image.min() >= 0, (backend, lod)
