"""One radiance function, two bakes: the GL cubemap and the lat-long image agree."""
import numpy as np
import pytest

from scenes import Environment
from scenes import environment as env


def _dirs(n=4000, seed=0):
    d = np.random.default_rng(seed).standard_normal((n, 3))
    return d / np.linalg.norm(d, axis=1, keepdims=True)


def test_cubemap_and_latlong_agree():
    e = Environment()
    d = _dirs()
    ref = env.radiance(e, d)
    cube = env.sample_cubemap(env.bake_cubemap(e), d)
    ll = env.sample_latlong(env.bake_latlong(e), d)
    scale = ref.max()
    assert np.abs(cube - ref).max() / scale < 0.002
    assert np.abs(ll - ref).max() / scale < 0.002
    assert np.abs(cube - ll).max() / scale < 0.003


def test_face_and_latlong_conventions():
    e = Environment()
    cube = env.bake_cubemap(e, 16)
    # +Y face is the zenith, -Y the ground
    np.testing.assert_allclose(cube[2][7:9, 7:9].mean(axis=(0, 1)),
                               env.radiance(e, [[0, 1, 0]])[0], rtol=0.01)
    np.testing.assert_allclose(cube[3].mean(axis=(0, 1)), e.ground, rtol=1e-5)
    ll = env.bake_latlong(e, 64, 32)
    # row 0 is the zenith; Mitsuba's u = 0.5 looks along +z... u=0 along -z
    d = env.latlong_dirs(64, 32)
    assert d[0, 0, 1] > 0.99 and d[-1, 0, 1] < -0.99
    assert d[16, 0, 2] < -0.99 and abs(d[16, 32, 2] - 1) < 0.01
    assert ll.shape == (32, 64, 3)


def test_none_environment_is_black():
    assert not env.bake_cubemap(Environment(type="none"), 8).any()


@pytest.mark.parametrize("size", [(64, 32), (2048, 1024)])
def test_the_latlong_bake_is_the_radiance_of_every_texel(size):
    """The bake computes one column and repeats it (the sky depends on elevation only): it
    must equal the radiance evaluated texel by texel, bit for bit."""
    for e in (Environment(), Environment(zenith=(0.1, 0.3, 0.9), horizon=(2.0, 1.5, 1.0),
                                         ground=(0.05, 0.04, 0.03), intensity=3.0)):
        full = env.radiance(e, env.latlong_dirs(*size)).astype(np.float32)
        np.testing.assert_array_equal(env.bake_latlong(e, *size), full)
