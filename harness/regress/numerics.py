"""Numerics of the shading library on the GL device against float64 references.

`Evaluator` runs the library's own GLSL functions (shaders/numerics.comp includes the same
entry_solver.glsl, lod.glsl and optics.glsl the renderers use) on arrays of inputs. The
references are independent: the refracted-light entry points come from plain float64
bisection on the unsquared relation g(alpha) = 2 asin(sin(alpha)/n) - alpha = +-psi."""
from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np

from scenes import InputError

FUNCS = {"entry": 0, "lod": 1, "cap": 2, "fresnel": 3, "lod_distance": 4}
N_MIN, N_MAX = 1.0001, 3.0
N_GRID = (1.0001, 1.01, 1.333, math.sqrt(2), 1.5, 1.8, 1.99, 2.0, 2.001, 2.5, 3.0)


# --- float64 references ------------------------------------------------------------------

def g(alpha, n):
    return 2 * np.arcsin(np.sin(alpha) / n) - alpha


def caustic_alpha(n):
    """Interior extremum of g (cos^2 alpha = (n^2 - 1)/3), or pi/2 when n >= 2."""
    return math.acos(math.sqrt((n * n - 1) / 3)) if n < 2 else math.pi / 2


def _g_minus(a, n, y):
    """The sign of g(a) - y without cancellation: g(a) = y <=> n sin(B) = sin(a), B = (a + y)/2,
    and n sin B - sin a = (n - 2) sin B + 4 cos((2a + y)/4) sin(y/4) + 4 sin(a/2) sin^2(a/4),
    of the opposite sign for |y| < pi/2 (the difference itself lost every digit at n = 2 for
    a root below a ~ 3e-8)."""
    h = ((n - 2) * np.sin(0.5 * (a + y)) + 4 * np.cos(0.25 * (2 * a + y)) * np.sin(0.25 * y)
         + 4 * np.sin(0.5 * a) * np.sin(0.25 * a) ** 2)
    return -h


def ref_entry(n, psi, iters=200):
    """All real paths for one n and psi (M,): alpha (M,3) NaN-padded ascending, side (M,3),
    count (M,). Bisection on each monotone piece of g, float64."""
    psi = np.asarray(psi, np.float64)
    a_c = caustic_alpha(n)
    pieces = [(0.0, a_c)] + ([(a_c, math.pi / 2)] if a_c < math.pi / 2 else [])
    roots, sides = [], []
    for s, y in ((1.0, psi), (-1.0, -psi)):
        for lo0, hi0 in pieces:
            glo, ghi = g(lo0, n), g(hi0, n)
            ok = (min(glo, ghi) <= y) & (y <= max(glo, ghi))
            if s < 0:
                ok &= psi > 0
            if lo0 > 0:
                ok &= y != glo              # the caustic root belongs to the first piece
            lo, hi = np.full_like(psi, lo0), np.full_like(psi, hi0)
            inc = ghi > glo
            for _ in range(iters):
                mid = 0.5 * (lo + hi)
                below = (_g_minus(mid, n, y) < 0) == inc
                lo, hi = np.where(below, mid, lo), np.where(below, hi, mid)
            roots.append(np.where(ok, 0.5 * (lo + hi), np.nan))
            sides.append(np.where(ok, s, np.nan))
    pad = [np.full_like(psi, np.nan)] * max(0, 3 - len(roots))
    a, sd = np.stack(roots + pad, 1), np.stack(sides + pad, 1)
    order = np.argsort(np.where(np.isnan(a), np.inf, a), axis=1)
    a, sd = np.take_along_axis(a, order, 1)[:, :3], np.take_along_axis(sd, order, 1)[:, :3]
    return a, sd, np.sum(~np.isnan(a), axis=1)


def ref_fresnel(ci, eta):
    """Unpolarized (T, R) from the amplitude coefficients, float64."""
    ci = np.asarray(ci, np.float64)
    ct = np.sqrt(1 - (1 - ci * ci) / (eta * eta))
    rs = (ci - eta * ct) / (ci + eta * ct)
    rp = (eta * ci - ct) / (eta * ci + ct)
    ts, tp = 2 * ci / (ci + eta * ct), 2 * ci / (eta * ci + ct)
    k = np.divide(eta * ct, ci, out=np.zeros_like(ci), where=ci > 0)   # beam-width ratio
    T = 0.5 * k * (ts * ts + tp * tp)
    return T, 0.5 * (rs * rs + rp * rp)


def ref_alpha0(R, d_eff, px_scale, dp):
    """alpha0 = 2 acos(1 - x) in float64 via the well-conditioned 4 asin(sqrt(x/2))."""
    x = dp * np.asarray(d_eff, np.float64) / (np.asarray(R, np.float64) * px_scale)
    return np.where(d_eff <= 0, 0.0, 4 * np.arcsin(np.minimum(1.0, np.sqrt(0.5 * x))))


# --- the GL side -------------------------------------------------------------------------

class Evaluator:
    def __init__(self, device: int | None = None):
        from backends import gl
        self.ctx = gl.create_context(device if device is not None else gl.egl_device_env())
        self.device = gl.device_string(self.ctx)
        self.kernels = {name: gl.compute(self.ctx, "numerics.comp", {"FUNC": k})
                        for name, k in FUNCS.items()}

    def run(self, func: str, inputs) -> np.ndarray:
        with self.ctx:                   # current again, whatever context was made since
            return self._run(func, inputs)

    def _run(self, func: str, inputs) -> np.ndarray:
        x = np.zeros((len(inputs), 4), np.float32)
        a = np.asarray(inputs, np.float32)
        x[:, :a.shape[1]] = a
        n = len(x)
        if n == 0:
            return np.zeros((0, 8), np.float32)
        src = self.ctx.buffer(x.tobytes())
        dst = self.ctx.buffer(reserve=n * 32)
        src.bind_to_storage_buffer(0)
        dst.bind_to_storage_buffer(1)
        k = self.kernels[func]
        k["u_count"].value = n
        k.run((n + 63) // 64)
        self.ctx.finish()
        out = np.frombuffer(dst.read(), np.float32).reshape(n, 8).copy()
        src.release()
        dst.release()
        return out

    def entry(self, n, psi) -> dict:
        n = np.broadcast_to(np.asarray(n, np.float32), np.shape(psi))
        o = self.run("entry", np.stack([n, np.asarray(psi, np.float32)], 1))
        t = np.where(o[:, 1:4] >= 0, o[:, 1:4], np.nan)
        return {"count": o[:, 0].astype(int), "t": t, "side": o[:, 4:7],
                "iterations": o[:, 7].astype(int)}

    def close(self):
        self.ctx.release()


# --- accuracy table ------------------------------------------------------------------------

# Below this the grazing-entry value of psi is the back pole itself (n = sqrt 2, where
# 2 asin(1/n) - pi/2 is 0 up to libm rounding: +-2e-16 or 0 depending on the machine); the
# back-pole region covers it.
GRAZING_ON_POLE = 1e-9


def special_psi(n: float) -> dict:
    """Where paths merge or vanish: the caustic (g's extremum) and the grazing entry."""
    out = {"grazing entry": abs(float(g(math.pi / 2, n)))}
    if n < 2:
        out["caustic"] = float(g(caustic_alpha(n), n))
    return out


def regions(n: float, rng) -> dict:
    """psi samples (float32-representable) per region of one n."""
    special = [0.0, math.pi / 2, abs(float(g(math.pi / 2, n)))]
    if n < 2:
        special.append(float(g(caustic_alpha(n), n)))
    generic = rng.uniform(0, math.pi, 4000)
    far = np.min(np.abs(generic[:, None] - np.array(special)[None]), axis=1) > 1e-2
    out = {"generic": generic[far][:2000]}
    out["back pole"] = np.concatenate([[0.0], np.logspace(-8, -2, 200)])
    if n < 2:
        gm = float(g(caustic_alpha(n), n))
        eps = np.logspace(-7, -1, 100)
        out["caustic"] = np.concatenate([gm * (1 - eps), gm * (1 + eps)])
    gg = abs(float(g(math.pi / 2, n)))
    if gg > GRAZING_ON_POLE:
        eps = np.logspace(-7, -1, 100)
        out["grazing entry"] = np.concatenate([gg * (1 - eps), gg * (1 + eps)])
    out["terminator"] = math.pi / 2 + np.linspace(-0.05, 0.05, 101)
    return {k: np.clip(v, 0, math.pi).astype(np.float32) for k, v in out.items()}


def compare_entry(ev: Evaluator, n: float, psi32, special: float | None = None) -> dict:
    """GL (float32) against float64 at the same float32 inputs; with `special`, how close
    (relative) to it the path-count disagreements all lie."""
    n32 = float(np.float32(n))
    gl = ev.entry(n32, psi32)
    a, side, cnt = ref_entry(n32, psi32.astype(np.float64))
    t_ref = np.sin(a) / n32
    same = gl["count"] == cnt
    err = np.abs(gl["t"] - t_ref) / np.maximum(t_ref, 1e-6)
    err = np.where(np.isnan(t_ref) & np.isnan(gl["t"]), 0.0, err)
    worst = float(np.nanmax(err[same])) if same.any() and np.isfinite(err[same]).any() else 0.0
    # roots of opposite sides closer than float32 can tell apart (n = 1.8, psi = 2.8e-8:
    # 0.902053612 and 0.902053854) have no defined order: their sides are not compared
    close = np.zeros(side.shape, bool)
    gap = np.abs(np.diff(a, axis=1)) <= 4e-7 * np.abs(a[:, 1:])
    close[:, 1:] |= gap
    close[:, :-1] |= gap
    sides_ok = np.all((side == gl["side"]) | np.isnan(side) | close, axis=1)
    band = 0.0
    if (~same).any():
        band = float(np.max(np.abs(psi32[~same] - special) / special)) if special else \
            float("inf")
    return {"cases": int(len(psi32)), "count_mismatch": int((~same).sum()), "mismatch_band": band,
            "side_mismatch": int((same & ~sides_ok).sum()), "worst_rel_t": worst,
            "finite": bool(np.isfinite(np.where(np.isnan(gl["t"]), 0, gl["t"])).all()),
            "iter_p50": float(np.percentile(gl["iterations"], 50)),
            "iter_p99": float(np.percentile(gl["iterations"], 99)),
            "iter_max": int(gl["iterations"].max()),
            "paths_max": int(cnt.max())}


def accuracy_table(ev: Evaluator, seed: int = 0) -> list[dict]:
    rng = np.random.default_rng(seed)
    rows = []
    for n in N_GRID:
        sp = special_psi(n)
        for region, psi in regions(n, rng).items():
            rows.append({"n": n, "region": region,
                         **compare_entry(ev, n, psi, sp.get(region))})
    return rows


def format_table(rows, device: str) -> str:
    head = (f"{'n':>7} {'region':14} {'cases':>6} {'paths':>5} {'count!=':>7} "
            f"{'within':>8} {'worst rel t':>12} {'iter p50':>8} {'p99':>5} {'max':>4}")
    lines = [f"entry-point solver, float32 on {device} vs float64 (same float32 inputs);",
             "count!= : cases whose number of real paths differs, all within a relative "
             "distance 'within' of the caustic / grazing value", head]
    for r in rows:
        lines.append(f"{r['n']:7.4f} {r['region']:14} {r['cases']:6d} {r['paths_max']:5d} "
                     f"{r['count_mismatch']:7d} {r['mismatch_band']:8.1e} "
                     f"{r['worst_rel_t']:12.2e} {r['iter_p50']:8.0f} "
                     f"{r['iter_p99']:5.0f} {r['iter_max']:4d}")
    return "\n".join(lines)


# --- user cases ------------------------------------------------------------------------------

OUT_COLUMNS = ["n", "psi_deg", "paths", "t1", "t2", "t3", "side1", "side2", "side3",
               "iterations"]


def read_cases(path) -> tuple[np.ndarray, np.ndarray]:
    path = Path(path)
    try:
        with open(path, newline="") as f:
            reader = csv.DictReader(f)
            cols = reader.fieldnames or []
            if "n" not in cols or "psi_deg" not in cols:
                raise InputError("--input", f"{path} needs the columns n,psi_deg; has "
                                 f"{','.join(cols) or 'none'}")
            n, psi = [], []
            for i, row in enumerate(reader, start=2):
                try:
                    nv, pv = float(row["n"]), float(row["psi_deg"])
                except (TypeError, ValueError):
                    raise InputError(f"--input line {i}", f"n and psi_deg must be numbers, got "
                                     f"{row.get('n')!r}, {row.get('psi_deg')!r}") from None
                if not (N_MIN <= nv <= N_MAX):
                    raise InputError(f"--input line {i}", f"n must be in [{N_MIN:g}, {N_MAX:g}] "
                                     f"(the solver's validated domain), got {nv:g}")
                if not (0 <= pv <= 180):
                    raise InputError(f"--input line {i}", f"psi_deg must be in [0, 180], got "
                                     f"{pv:g}")
                n.append(nv)
                psi.append(pv)
    except FileNotFoundError:
        raise InputError("--input", f"no such file: {path}") from None
    return np.array(n), np.array(psi)


def solve_cases(ev: Evaluator, n, psi_deg) -> list[dict]:
    o = ev.run("entry", np.stack([n, np.radians(psi_deg)], 1))
    rows = []
    for k in range(len(n)):
        c = int(o[k, 0])
        row = {"n": repr(float(n[k])), "psi_deg": repr(float(psi_deg[k])), "paths": c,
               "iterations": int(o[k, 7])}
        for j in range(3):
            row[f"t{j + 1}"] = f"{o[k, 1 + j]:.9g}" if j < c else ""
            row[f"side{j + 1}"] = f"{int(o[k, 4 + j]):+d}" if j < c else ""
        rows.append(row)
    return rows


def write_cases(path, rows):
    from harness.jobs import output
    import io
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=OUT_COLUMNS, lineterminator="\n")
    w.writeheader()
    w.writerows(rows)
    output.write_text(path, buf.getvalue())
