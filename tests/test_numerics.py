"""The shading library's numerics, run as GLSL on the GL device against float64."""
import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from harness.regress import numerics as nm
from tests.conftest import run_cli

pytestmark = pytest.mark.gl

# float32 limits, stated: relative error of t = sin(beta) away from the special points
# (the back pole included: the residual has no cancellation there, even at n = 2, where
# g(alpha) ~ -alpha^3 / 8), and at the caustic (a double root: error ~ sqrt(eps))
T_GENERIC, T_CAUSTIC = 2e-6, 5e-3
BAND = 3e-5           # path counts may differ only this close (relative) to caustic/grazing


@pytest.fixture(scope="module")
def ev():
    e = nm.Evaluator()
    yield e
    e.close()


@pytest.fixture(scope="module")
def table(ev):
    return nm.accuracy_table(ev)


@pytest.mark.parametrize("n", nm.N_GRID)
def test_hard_case_grid(table, n):
    rows = {r["region"]: r for r in table if r["n"] == n}
    for region, r in rows.items():
        assert r["finite"], region
        assert r["iter_max"] <= 40, region
        assert r["side_mismatch"] == 0, region
    assert rows["generic"]["count_mismatch"] == 0
    assert rows["generic"]["worst_rel_t"] <= T_GENERIC
    assert rows["generic"]["iter_p99"] <= 20
    assert rows["terminator"]["count_mismatch"] == 0
    pole = rows["back pole"]
    assert pole["worst_rel_t"] <= T_GENERIC
    assert pole["iter_max"] <= 12
    if abs(n - math.sqrt(2)) > 1e-3:          # at sqrt(2) the grazing root sits on the pole
        assert pole["count_mismatch"] == 0
    for region in ("caustic", "grazing entry"):
        if region in rows:
            assert rows[region]["mismatch_band"] <= BAND, (region, rows[region])
            assert rows[region]["worst_rel_t"] <= T_CAUSTIC


def test_the_side_check_still_catches_a_swapped_side(ev):
    """Roots too close for float32 to order are exempt from the side comparison; roots that
    are apart are not: a solver that reports the wrong side for them must be caught."""
    psi = nm.regions(1.5, np.random.default_rng(0))["generic"][:300]

    class Swapped:
        def entry(self, n, x):
            out = ev.entry(n, x)
            out["side"] = -out["side"]               # every root on the other side
            return out

    with_paths = int((ev.entry(1.5, psi)["count"] > 0).sum())
    assert with_paths >= 10
    assert nm.compare_entry(ev, 1.5, psi)["side_mismatch"] == 0
    # every case with a path is caught (generic roots are never within float32 of another)
    assert nm.compare_entry(Swapped(), 1.5, psi)["side_mismatch"] == with_paths


def test_three_paths_near_the_back_pole(ev):
    out = ev.entry(1.5, np.array([0.01, 0.05], np.float32))
    assert list(out["count"]) == [3, 3]
    assert set(out["side"][0]) == {1.0, -1.0}


@pytest.mark.parametrize("n", nm.N_GRID)
def test_no_false_roots(ev, n):
    """Every root the shader reports is a real light path: a float64 root of the unsquared
    relation on the same side lies next to it (the quartic's false roots lie far away)."""
    psi = np.random.default_rng(1).uniform(0, 1.2, 3000).astype(np.float32)
    out = ev.entry(n, psi)
    n32 = float(np.float32(n))
    a, side, cnt = nm.ref_entry(n32, psi.astype(np.float64))
    t_ref = np.sin(a) / n32
    for k in range(3):
        ok = out["count"] > k
        t = out["t"][ok, k].astype(np.float64)[:, None]
        same_side = side[ok] == out["side"][ok, k][:, None]
        dist = np.where(same_side, np.abs(t_ref[ok] - t), np.inf).min(axis=1)
        assert np.all(dist <= 1e-3 * t[:, 0] + 1e-6), (k, dist.max())


@settings(max_examples=60, deadline=None)
@given(n=st.floats(nm.N_MIN, nm.N_MAX), psi=st.floats(0, math.pi))
def test_property_matches_float64(ev, n, psi):
    n32, p32 = float(np.float32(n)), np.float32(psi)
    if p32 < np.finfo(np.float32).tiny:
        # GLSL lets every operation flush subnormals to zero, so on a subnormal psi the device's
        # result is undefined (llvmpipe flushes some operations and not others): give it 0
        p32 = np.float32(0)
    out = ev.entry(n32, np.array([p32]))
    a, side, cnt = nm.ref_entry(n32, np.array([float(p32)]))
    t = out["t"][0]
    assert np.all(np.isfinite(t[: out["count"][0]])) and out["iterations"][0] <= 40
    near = [v for v in nm.special_psi(n32).values() if v > 0]
    if any(abs(float(p32) - v) <= BAND * v for v in near) or abs(n32 - math.sqrt(2)) < 1e-3:
        return
    assert out["count"][0] == cnt[0]
    ref_t = np.sin(a[0, : cnt[0]]) / n32
    assert np.allclose(t[: cnt[0]], ref_t, rtol=1e-4, atol=1e-30)


def test_lod_alpha0_is_well_conditioned(ev):
    x = np.logspace(-12, 0.4, 400)
    R, px, dp = np.ones_like(x), np.ones_like(x), np.ones_like(x)
    got = ev.run("lod", np.stack([R, x, px, dp], 1))[:, 0].astype(np.float64)
    want = nm.ref_alpha0(1.0, x.astype(np.float32).astype(np.float64), 1.0, 1.0)
    assert np.all(np.abs(got - want) / want < 5e-5)   # the device's atan/sqrt, not the form
    naive = 2 * np.arccos(np.float32(1) - np.float32(x[0]))         # what the paper writes
    assert np.abs(naive - want[0]) / want[0] > 0.5                    # loses every digit


def test_lod_level_is_the_least_that_meets_the_error(ev):
    a0 = np.random.default_rng(2).uniform(0.02, 1.5, 500)
    # feed alpha0 through the library: x = 2 sin^2(alpha0/4) gives alpha0 back
    x = 2 * np.sin(a0 / 4) ** 2
    out = ev.run("lod", np.stack([np.ones_like(x), x, np.ones_like(x), np.ones_like(x)], 1))
    L = out[:, 1].astype(int)
    got_a0 = out[:, 0].astype(np.float64)
    free = L < 64                                    # 64 = GL_MAX_TESS_GEN_LEVEL here: clamped
    assert np.all(2 * np.arctan(1 / L[free]) <= got_a0[free] * (1 + 1e-4))   # ceil: <= dp
    big = L > 1
    assert np.all(2 * np.arctan(1 / (L[big] - 1)) > got_a0[big] * (1 - 1e-3))   # least such L
    edge = ev.run("lod", [[1, 100.0, 1, 1], [1, 0.0, 1, 1], [1, -1.0, 1, 1], [1e-9, 5, 1, 1]])
    assert edge[0, 1] == 1 and edge[3, 1] == 1                        # tiny / far: minimum
    assert edge[1, 1] == edge[2, 1] == 64                             # at / behind the eye


def test_lod_distance_handles_behind_and_beside_the_eye(ev):
    out = ev.run("lod_distance", [[0, 0, -2], [1, 0, -1], [0, 0, 0], [0, 0, 3]])[:, 0]
    np.testing.assert_allclose(out[:2], [2.0, 1 / math.sqrt(2)], rtol=1e-6)
    assert out[2] == 0 and out[3] == 0


def test_cap_mapping_centre_rim_corners(ev):
    uv = np.array([[0.5, 0.5, 1.0], [0.0, 0.0, 1.0], [1.0, 0.5, 1.0], [1.0, 1.0, 0.6],
                   [0.5, 0.5, 0.6], [0.0, 0.25, 1.0]], np.float32)
    q = ev.run("cap", uv)
    assert np.isfinite(q).all()
    np.testing.assert_allclose(q[0, :3], [0, 0, 1], atol=1e-7)          # centre: no 0/0
    np.testing.assert_allclose(q[:, 3], 1.0, atol=1e-6)                 # on the unit sphere
    np.testing.assert_allclose(q[1, :3], [-math.sqrt(0.5), -math.sqrt(0.5), 0], atol=1e-6)
    np.testing.assert_allclose(q[2, :3], [1, 0, 0], atol=1e-7)          # rim at z = 0
    np.testing.assert_allclose(q[3, 2], 0.8, atol=1e-6)                 # rim of a smaller cap


def test_fresnel_normal_and_grazing(ev):
    ci = np.concatenate([[1.0], np.logspace(-7, 0, 300)])
    for eta in (1.0001, 1.333, 2.0, 3.0):
        out = ev.run("fresnel", np.stack([ci, np.full_like(ci, eta)], 1))
        T, R = nm.ref_fresnel(ci.astype(np.float32).astype(np.float64),
                              float(np.float32(eta)))
        np.testing.assert_allclose(out[0, 0], 4 * eta / (eta + 1) ** 2, rtol=1e-6)
        np.testing.assert_allclose(out[0, 1], ((eta - 1) / (eta + 1)) ** 2, rtol=1e-4, atol=1e-9)
        assert np.all(np.abs(out[:, 0] - T) <= 1e-5 * T + 1e-12)   # direct form keeps digits
        np.testing.assert_allclose(out[:, 0] + out[:, 1], 1.0, atol=1e-5)


def test_numerics_cli(tmp_path):
    p = run_cli("numerics")
    assert p.returncode == 0, p.stderr
    assert "caustic" in p.stdout and "worst rel t" in p.stdout
    cases = tmp_path / "cases.csv"
    cases.write_text("n,psi_deg\n1.5,0.5\n1.333,20\n2.5,170\n1.5,0\n")
    out = tmp_path / "out.csv"
    p = run_cli("numerics", "solve", "--input", cases, "--output", out)
    assert p.returncode == 0, p.stderr
    lines = out.read_text().splitlines()
    assert lines[0] == ",".join(nm.OUT_COLUMNS)
    r1 = lines[1].split(",")
    assert r1[2] == "3" and r1[3] and r1[6] in ("+1", "-1")
    assert lines[3].split(",")[2] == "0" and lines[3].split(",")[3] == ""
    cases.write_text("n,psi_deg\n3.5,10\n")
    p = run_cli("numerics", "solve", "--input", cases, "--output", out)
    assert p.returncode == 2 and "line 2" in p.stderr and "[1.0001, 3]" in p.stderr
    assert out.read_text().splitlines()[0] == ",".join(nm.OUT_COLUMNS)     # old file intact
