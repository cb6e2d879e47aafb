"""What the reference itself would score against the truth: the floor of every droplet score.

The SSIM between two half-spp estimates sits below what the full estimate scores (on one large
droplet a correct renderer scored 0.961 against a half-vs-half "floor" of 0.898). SSIM's
contrast-structure term per window is (2 cov + C2) / (var_a + var_b + C2): with independent
noise of variances v_a, v_b on one signal of variance s it is (2 s + C2) / (2 s + v_a + v_b +
C2), so the defect D = 1 - SSIM depends on v_a + v_b and saturates, D = v / (2 s + v + C2)
per window. Shards of one reference have noise variance sigma^2 each: two disjoint groups of p
and q shards differ with v = sigma^2 u, u = 1/p + 1/q, and the estimate of R shards differs from
the truth with u = 1/R. So D is measured between disjoint random groups of many sizes, fitted
as D(u) = alpha u / (1 + gamma u), and read at u = 1/R: the floor is 1 - D(1/R) (FLIP alike).
With only two renders (a fixed-spp GT: seed 0 the reference, seed 1 the check) there is one
point, u = 2; then gamma = 0: D(1) = D(2) / 2, an underestimate of the defect where D
saturates.

Validated against much longer references (tests/test_accuracy.py): tire spray 10^3 without
the sun within 0.01; one large droplet optimistic by 0.008-0.011 (the mean of 8 GTs of 8
shards: one GT's score is a draw that spreads 0.01 about it). Not valid where sub-pixel sun
glints dominate the noise (tire spray with the sun): there D grows again with spp (each extra
sample may catch a glint that saturates the tone map) until glints resolve, so no fit to a
few shards extrapolates, and no longer reference stands in for the truth either (measured: a 128-spp GT
against a 1152-spp one scored 0.951, predicted 0.985; two GTs of 1024, 2048, 4096 and 8192 spp
of tire spray 10^4 agreed at 0.870, 0.854, 0.843 and 0.837). A GT of shards says so: `converges` is
False where the defect does not fall as its groups hold more samples; the floor, and every
score normalised by it, is then not a measurement."""
from __future__ import annotations

import numpy as np

from harness.gt import converge
from harness.score import droplet_metrics as dm

DEFECTS = ("ssim_cov", "ssim_covered", "flip_cov")
NOT_CONVERGING = ("the GT's shards agree less as they hold more samples (sub-pixel glints that "
                  "do not resolve at this spp): its floor and the normalised scores are not "
                  "measurements")
MAX_SPLITS = 16        # group-size pairs per draw (an SSIM of the frame each: 0.1 s at 640x360)
DRAWS = 2              # random partitions per pair
FLIP_SPLITS = 6        # FLIP is 5x dearer: fewer pairs, one draw


def _defect(name, value):
    if value is None:
        return None
    return value if name in dm.LOWER_IS_BETTER else 1.0 - value


def _sizes(n, smallest):
    """Group sizes to measure: every size up to 4, then roughly geometric."""
    out, k = [], smallest
    while k <= n:
        out.append(k)
        k = k + 1 if k < 4 else int(round(k * 1.5))
    return out


def split_defects(shards, coverage, kind="mean", with_flip=True, seed=0,
                  most=MAX_SPLITS) -> list:
    """[(p, q, {metric: defect})] between disjoint random groups of p and q shards."""
    s = len(shards)
    smallest = 3 if kind == "mom" else 1           # a median-of-means needs 3 groups
    combos = [(p, q) for p in _sizes(s, smallest) for q in _sizes(s, smallest)
              if p <= q and p + q <= s]
    if len(combos) > most:                         # keep the extremes and a spread between
        pick = np.unique(np.linspace(0, len(combos) - 1, most).round().astype(int))
        combos = [combos[i] for i in pick]
    rng = np.random.default_rng(seed)
    out = []
    for p, q in combos:
        perm = rng.permutation(s)
        sc = dm.region_scores(converge.estimate(shards[perm[:p]], kind),
                              converge.estimate(shards[perm[p:p + q]], kind), coverage,
                              with_flip=with_flip)
        out.append((p, q, {m: _defect(m, sc[m]) for m in DEFECTS}))
    return out


def fit(obs) -> tuple[float, float]:
    """(alpha, gamma) of D(u) = alpha u / (1 + gamma u) from [(p, q, D)]; one point: gamma 0."""
    u = np.array([1 / p + 1 / q for p, q, _ in obs])
    d = np.array([x for _, _, x in obs])
    if len(set(u.round(12))) < 2:
        return float(d.mean() / u.mean()), 0.0
    from scipy.optimize import curve_fit
    try:
        (a, g), _ = curve_fit(lambda u, a, g: a * u / (1 + g * u), u, d,
                              p0=(max(d.max(), 1e-9) / u.max(), 0.1),
                              bounds=([0, 0], [1e6, 1e6]), maxfev=5000)
    except RuntimeError:                           # no convergence: linear through 0
        return float((u * d).sum() / (u * u).sum()), 0.0
    return float(a), float(g)


def falls_with_samples(obs) -> bool | None:
    """Whether the defect falls as the groups hold more samples (rises with u), as it does
    for a reference that converges (or has none: noiseless shards); None with a single group
    size (two seeds)."""
    u = np.array([1 / p + 1 / q for p, q, _ in obs])
    d = np.array([x for _, _, x in obs])
    if len(set(u.round(12))) < 2:
        return None
    return bool(d.max() < 1e-9 or np.polyfit(u, d, 1)[0] > 0)


def defect(f: dict, u: float) -> float:
    """The fitted defect at u = 1/p + 1/q (1/R against the truth)."""
    return f["alpha"] * u / (1 + f["gamma"] * u)


def predicted_floor(shards, coverage, kind="mean", ref_shards=None, with_flip=True) -> dict:
    """The scores the estimate of `ref_shards` shards (default all of them) would get against
    the truth: {'ssim_cov': .., 'ssim_covered': .., 'flip_cov': .., 'fit': {...},
    'converges': whether ssim_cov's defect falls with samples (None: one group size)}."""
    shards = np.asarray(shards)
    n = ref_shards or len(shards)
    obs = [o for seed in range(DRAWS) for o in split_defects(shards, coverage, kind, False,
                                                             seed)]
    if with_flip:
        obs += [(p, q, {"flip_cov": d["flip_cov"]})
                for p, q, d in split_defects(shards, coverage, kind, True, DRAWS, FLIP_SPLITS)]
    out = {"ref_shards": int(n), "splits": len(obs), "fit": {}, "converges": None}
    for m in DEFECTS:
        pts = [(p, q, d[m]) for p, q, d in obs if d.get(m) is not None]
        if not pts:
            out[m] = None
            continue
        a, g = fit(pts)
        out["fit"][m] = {"alpha": a, "gamma": g}
        if m == "ssim_cov":
            out["converges"] = falls_with_samples(pts)
        d = defect(out["fit"][m], 1 / n)
        out[m] = d if m in dm.LOWER_IS_BETTER else 1.0 - d
    return out
