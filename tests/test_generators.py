"""Generators: determinism, counts, radius statistics, occlusion share, the VoF rule."""
import numpy as np
import pytest

from scenes import vof
from scenes.generators import GENERATORS, HARD_CASES, generate
from scenes.visibility import centre_occluded, in_view


@pytest.mark.parametrize("name", sorted(GENERATORS))
def test_deterministic_and_counted(name):
    a = generate(name, 1500, seed=11)
    b = generate(name, 1500, seed=11)
    c = generate(name, 1500, seed=12)
    assert a.droplets.centers.tobytes() == b.droplets.centers.tobytes()
    assert a.droplets.radii.tobytes() == b.droplets.radii.tobytes()
    if name != "hard-cases":
        assert a.count == 1500
        assert a.droplets.centers.tobytes() != c.droplets.centers.tobytes()
    assert a.droplets.centers.dtype == np.float32 and a.droplets.radii.dtype == np.float32


@pytest.mark.parametrize("name,median,sigma", [("tire-spray", 4e-3, 0.45), ("rain", 5e-3, 0.35),
                                                ("cloud", 6e-3, 0.3)])
def test_radius_distribution_lognormal(name, median, sigma):
    r = generate(name, 20000, seed=1).droplets.radii.astype(np.float64)
    lr = np.log(r)
    assert abs(np.median(lr) - np.log(median)) < 0.05
    assert abs(lr.std() - sigma) / sigma < 0.08


def test_tire_spray_occluded_share():
    """From the default camera a large share of the spray is behind the tyre and body."""
    s = generate("tire-spray", 3000, seed=0)
    v = in_view(s)
    occ = centre_occluded(s)
    assert v.mean() > 0.9
    assert 0.3 <= occ[v].mean() <= 0.7, occ[v].mean()


def test_tire_spray_droplets_outside_occluders():
    s = generate("tire-spray", 5000, seed=2)
    c, r = s.droplets.centers, s.droplets.radii
    assert (c[:, 1] > r).all()
    tire = s.occluders[1]
    rel = c - np.asarray(tire.center)
    radial = np.hypot(rel[:, 1], rel[:, 2])
    inside = (radial < tire.radius + r) & (np.abs(rel[:, 0]) < tire.length / 2 + r)
    assert not inside.any()


@pytest.mark.parametrize("case", HARD_CASES)
def test_hard_cases_build(case):
    s = generate("hard-cases", 20, 0, params={"case": case})
    assert s.count >= 1 and s.name == f"hard-cases:{case}"


# --- the VoF rule on constructed fields with known answers ---------------------------------

def _grid(n=6, refined=None):
    ref = np.zeros((n, n, n), bool) if refined is None else refined
    return vof.LeafGrid((0, 0, 0), 1.0, ref)


def _leaf_at(g, p):
    i = (np.asarray(p) / (g.h / 2)).astype(int)
    return g.leaf[tuple(i)]


def test_vof_single_cell_is_droplet():
    g = _grid()
    f = np.zeros(g.n_leaves)
    k = _leaf_at(g, (2.5, 2.5, 2.5))
    f[k] = 0.3
    c, r = vof.droplets_from_vof(g, f, 0.05)
    assert len(c) == 1
    np.testing.assert_allclose(c[0], [2.5, 2.5, 2.5])
    np.testing.assert_allclose(r[0], np.cbrt(3 * 0.3 / (4 * np.pi)))


def test_vof_neighbours_above_threshold_block():
    g = _grid()
    f = np.zeros(g.n_leaves)
    f[_leaf_at(g, (2.5, 2.5, 2.5))] = 0.3
    f[_leaf_at(g, (3.5, 2.5, 2.5))] = 0.3          # face neighbour: neither is a droplet
    f[_leaf_at(g, (0.5, 0.5, 0.5))] = 0.3
    f[_leaf_at(g, (1.5, 1.5, 0.5))] = 0.3          # diagonal only: both are droplets
    f[_leaf_at(g, (5.5, 5.5, 5.5))] = 0.3
    f[_leaf_at(g, (4.5, 5.5, 5.5))] = 0.04         # below threshold: does not block
    c, _ = vof.droplets_from_vof(g, f, 0.05)
    got = sorted(map(tuple, np.round(c, 3)))
    assert got == [(0.5, 0.5, 0.5), (1.5, 1.5, 0.5), (5.5, 5.5, 5.5)]


def test_vof_resolved_liquid_is_not_droplets():
    g = _grid()
    f = np.zeros(g.n_leaves)
    lf = g.leaf[:, :4, :]                           # the lower 2 coarse layers full
    f[np.unique(lf)] = 1.0
    c, _ = vof.droplets_from_vof(g, f, 0.05)
    assert len(c) == 0


def test_vof_across_refinement_levels():
    ref = np.zeros((6, 6, 6), bool)
    ref[2, 2, 2] = True                              # coarse cell [2,3)^3 split in 8
    g = _grid(refined=ref)
    assert g.n_leaves == 6 ** 3 - 1 + 8
    f = np.zeros(g.n_leaves)
    fine = _leaf_at(g, (2.25, 2.25, 2.25))
    f[fine] = 0.4                                    # a droplet in a fine cell
    c, r = vof.droplets_from_vof(g, f, 0.05)
    np.testing.assert_allclose(c, [[2.25, 2.25, 2.25]])
    np.testing.assert_allclose(r, [np.cbrt(3 * 0.4 * 0.125 / (4 * np.pi))])
    coarse = _leaf_at(g, (1.5, 2.5, 2.5))            # touches fine cells of the split cell
    f[coarse] = 0.3
    f[fine] = 0.0
    f[_leaf_at(g, (2.25, 2.75, 2.25))] = 0.2         # fine neighbour across the level
    c, _ = vof.droplets_from_vof(g, f, 0.05)
    assert len(c) == 0


def test_vof_generator_recovers_planted_droplets():
    rng = np.random.default_rng(5)
    g, f = vof.synthetic_field(800, rng, 0.05)
    c, r = vof.droplets_from_vof(g, f, 0.05)
    assert len(c) == 800                             # every planted one, no pool cell
    s = generate("vof", 800, seed=5)
    assert s.count == 800
