"""`dropbench bench --against REF`: this checkout (A) against a git revision (B), measured
interleaved in one sitting — asv's `continuous`, because on a shared machine the speed drifts
more between an hour-old baseline and now than the regressions worth catching.

REF is checked out into a worktree (results/bench/worktrees/<commit>) with its own environment:
this checkout's .venv when REF's pyproject.toml and scripts/setup.sh are the same (the
interpreter imports the worktree's code, its working folder coming first on sys.path), else
REF's own set-up. Then `pairs` times, in random order, A and B each run the selected benchmarks
in a fresh process; per benchmark the paired ratios A_i / B_i give the geometric mean ratio and
a percentile-bootstrap confidence interval over the pairs. A regression: the interval's lower
bound above 1 + threshold; faster: its upper bound below 1 / (1 + threshold). Each benchmark's
image is compared too: SSIM of A's against B's below bench.IMAGE_SSIM is reported as "image
changed", apart from speed, so a faster but different renderer does not pass silently."""
from __future__ import annotations

import filecmp
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

from scenes import InputError
from harness.regress import bench

def _git(*args, cwd=bench.REPO) -> str:
    p = subprocess.run(["git", *args], cwd=cwd, capture_output=True, text=True)
    if p.returncode != 0:
        raise InputError("--against", f"git {' '.join(args)}: {p.stderr.strip() or 'failed'}")
    return p.stdout.strip()


def default_ref() -> str:
    """The merge base with main (or master): what this branch changed."""
    for branch in ("main", "master"):
        try:
            return _git("merge-base", "HEAD", branch)
        except InputError:
            continue
    raise InputError("--against", "no main or master branch to take the merge base with; "
                     "give a revision, e.g. --against HEAD~1")


def worktree(ref: str, root: Path) -> tuple[str, Path]:
    """(commit, folder): REF checked out once per commit, reused afterwards."""
    commit = _git("rev-parse", "--verify", f"{ref}^{{commit}}")
    wt = Path(root) / "worktrees" / commit[:12]
    if not (wt / "tests" / "benchmarks").is_dir():
        wt.parent.mkdir(parents=True, exist_ok=True)
        subprocess.run(["git", "worktree", "remove", "--force", str(wt)], cwd=bench.REPO,
                       capture_output=True)
        _git("worktree", "add", "--detach", "--force", str(wt.resolve()), commit)
    return commit, wt


def interpreter(wt: Path) -> str:
    """This checkout's Python where REF needs the same environment, else REF's own set-up."""
    same = all((wt / f).exists() and filecmp.cmp(bench.REPO / f, wt / f, shallow=False)
               for f in ("pyproject.toml", "scripts/setup.sh"))
    if same:
        return sys.executable
    if subprocess.call(["bash", str(wt / "scripts" / "setup.sh")], cwd=wt) != 0:
        raise RuntimeError(f"the set-up of {wt} failed")
    return str(wt / ".venv" / "bin" / "python")


def run_side(repo: Path, python: str, out: Path, select, rounds, warmup, env, log) -> dict:
    """One process running the selected benchmarks of `repo`: name -> {median s, image}."""
    imgs = out.with_suffix("")
    rc = bench.run_benchmarks(out, rounds, warmup, select, False,
                              {**env, "DROPBENCH_BENCH_IMAGES": str(imgs)}, repo=repo,
                              python=python, log=log)
    if rc != 0 or not out.exists():
        raise RuntimeError(f"the benchmarks of {repo} failed (pytest exit {rc}); log: {log}")
    return {n: {"median": r["median"], "image": imgs / f"{r['extra'].get('image', '')}"}
            for n, r in bench.load_run(out).items()}


def geometric_ci(ratios, conf=0.95, n_boot=10_000, seed=0):
    """Geometric mean of paired ratios and its percentile-bootstrap interval (over pairs)."""
    lr = np.log(np.asarray(ratios, np.float64))
    rng = np.random.default_rng(seed)
    boots = lr[rng.integers(0, len(lr), (n_boot, len(lr)))].mean(axis=1)
    lo, hi = np.quantile(boots, [(1 - conf) / 2, (1 + conf) / 2])
    return float(np.exp(lr.mean())), float(np.exp(lo)), float(np.exp(hi))


def verdict(lo, hi, threshold) -> str:
    if lo > 1 + threshold:
        return "REGRESSION"
    if hi < 1 / (1 + threshold):
        return "faster"
    return "same"


def against(ref=None, select=None, pairs=10, rounds=3, warmup=1, threshold=0.2, conf=0.95,
            root: Path = bench.ROOT, env_a=None, env_b=None, seed=None, progress=None):
    """The interleaved comparison; returns (summary, exit status: 1 on a regression or an
    image change)."""
    if pairs < 5:
        raise InputError("--pairs", f"at least 5 (a bootstrap over {pairs} pairs has no "
                         "interval worth the name), got {pairs}")
    ref = ref or default_ref()
    commit, wt = worktree(ref, root)
    py_b = interpreter(wt)
    rng = np.random.default_rng(seed)
    work = Path(tempfile.mkdtemp(prefix="ab-", dir=Path(root).resolve()))
    sides = {"A": (bench.REPO, sys.executable, env_a or {}), "B": (wt, py_b, env_b or {})}
    samples = {"A": [], "B": []}
    for i in range(pairs):
        for s in rng.permutation(["A", "B"]):
            repo, py, env = sides[s]
            samples[s].append(run_side(repo, py, work / f"{i:03d}-{s}.json", select, rounds,
                                       warmup, env, work / f"{i:03d}-{s}.log"))
        if progress:
            progress(i + 1, pairs)
    names = sorted(set(samples["A"][0]) & set(samples["B"][0]) - {bench.CONTROL})
    if not names:
        raise InputError("-k", f"no benchmark selected by {select!r} exists in both "
                         f"revisions")
    rows = []
    for n in names:
        ratios = [a[n]["median"] / b[n]["median"] for a, b in zip(samples["A"], samples["B"])]
        g, lo, hi = geometric_ci(ratios, conf)
        ss = bench.image_ssim(samples["A"][-1][n]["image"], samples["B"][-1][n]["image"])
        rows.append({"name": n, "a_ms": 1e3 * float(np.median([a[n]["median"]
                                                              for a in samples["A"]])),
                     "b_ms": 1e3 * float(np.median([b[n]["median"] for b in samples["B"]])),
                     "ratio": g, "lo": lo, "hi": hi, "pairs": len(ratios),
                     "verdict": verdict(lo, hi, threshold), "image_ssim": ss,
                     "image": "changed" if ss is not None and ss < bench.IMAGE_SSIM else
                     "same" if ss is not None else "not stored"})
    summary = {"against": ref, "commit": commit, "head": _git("rev-parse", "HEAD"),
               "pairs": pairs, "rounds": rounds, "threshold": threshold, "confidence": conf,
               "interval": "percentile bootstrap of the geometric mean of paired ratios",
               "rows": rows, "work": str(work), "device": bench.device_fingerprint()}
    bad = any(r["verdict"] == "REGRESSION" or r["image"] == "changed" for r in rows)
    return summary, 1 if bad else 0


def format_rows(rows) -> str:
    lines = [f"{'benchmark':62s} {'A ms':>8} {'B ms':>8} {'A/B':>6} {'interval':>15}  "
             f"{'verdict':10s} image"]
    for r in rows:
        img = r["image"] + (f" (SSIM {r['image_ssim']:.4f})" if r["image"] == "changed" else "")
        lines.append(f"{r['name'][:62]:62s} {r['a_ms']:8.2f} {r['b_ms']:8.2f} {r['ratio']:6.3f} "
                     f"[{r['lo']:.3f}, {r['hi']:.3f}]  {r['verdict']:10s} {img}")
    return "\n".join(lines)
