"""`dropbench bench`: the regression workflow over tests/benchmarks (pytest-benchmark).

A run is saved under results/bench/<device>/<time>.json; `--save-baseline` makes it the
baseline of this device; `--compare` tests it against that baseline. Baselines are kept per
device fingerprint (CPU model, GL renderer, Mitsuba variant): asked to compare across
devices, the command refuses. A benchmark is a regression only if it is slower beyond the
threshold after dividing out the control benchmark's ratio (fixed CPU work: a slower or
busier machine is not a regression) AND a one-sided Mann-Whitney U test on the rounds says
so (p < alpha), as asv does."""
from __future__ import annotations

import hashlib
import json
import os
import shutil
import subprocess
import sys
from datetime import datetime, timezone
from pathlib import Path


from scenes import InputError
from . import fingerprint

ROOT = Path("results/bench")
REPO = Path(__file__).resolve().parent.parent     # the benchmarks live in its tests/
CONTROL = "test_control"


def device_fingerprint() -> dict:
    """What the figures depend on: the CPU, the GL device and the reference's device (keys
    'gl' and 'mitsuba' kept as they are, so saved baselines still match)."""
    from backends.base import reference_name
    from .doctor import probe_backends
    ref = reference_name()
    probes = probe_backends(["gl-tess", ref])
    return {"cpu": fingerprint.cpu_model(),
            **{k: why if ok else None for k, (ok, why) in
               (("gl", probes["gl-tess"]), ("mitsuba", probes[ref]))}}


def device_id(fp: dict) -> str:
    return hashlib.sha1(json.dumps(fp, sort_keys=True).encode()).hexdigest()[:12]


def run_benchmarks(out_json: Path, rounds: int, warmup: int, select: str | None,
                   heavy: bool, env_extra: dict | None = None) -> int:
    out_json.parent.mkdir(parents=True, exist_ok=True)
    cmd = [sys.executable, "-m", "pytest", "tests/benchmarks", "-q", "-p", "no:cacheprovider",
           "--benchmark-enable", "--benchmark-only", f"--benchmark-json={out_json.resolve()}",
           "--benchmark-save-data", "--benchmark-disable-gc", "-o", "addopts="]
    if not heavy:
        cmd += ["-m", "not heavy"]
    if select:
        cmd += ["-k", select]
    env = dict(os.environ, DROPBENCH_BENCH_ROUNDS=str(rounds),
               DROPBENCH_BENCH_WARMUP=str(warmup), **(env_extra or {}))
    return subprocess.call(cmd, env=env, cwd=REPO)


def load_run(path: Path) -> dict:
    doc = json.loads(Path(path).read_text())
    return {b["name"]: {"data": list(b["stats"].get("data") or []),
                        "median": b["stats"]["median"], "extra": b.get("extra_info", {})}
            for b in doc["benchmarks"]}


def compare(base: dict, new: dict, threshold: float = 0.2, alpha: float = 0.01) -> list:
    """One row per benchmark in both runs: ratio new/base, normalised by the control's ratio,
    the Mann-Whitney p-value, and the verdict."""
    from scipy.stats import mannwhitneyu
    control = 1.0
    if CONTROL in base and CONTROL in new:
        control = new[CONTROL]["median"] / base[CONTROL]["median"]
    rows = []
    for name in sorted(set(base) & set(new)):
        if name == CONTROL:
            continue
        b, n = base[name], new[name]
        ratio = n["median"] / b["median"]
        norm = ratio / control
        p = 1.0
        if len(b["data"]) >= 3 and len(n["data"]) >= 3:
            p = float(mannwhitneyu(n["data"], b["data"], alternative="greater").pvalue)
        slower = norm > 1 + threshold and p < alpha
        faster = norm < 1 / (1 + threshold) and len(b["data"]) >= 3 and float(
            mannwhitneyu(n["data"], b["data"], alternative="less").pvalue) < alpha
        rows.append({"name": name, "base_ms": b["median"] * 1e3, "new_ms": n["median"] * 1e3,
                     "ratio": ratio, "normalized": norm, "p": p,
                     "ssim_base": b["extra"].get("ssim_droplets"),
                     "ssim_new": n["extra"].get("ssim_droplets"),
                     "verdict": "REGRESSION" if slower else "faster" if faster else "same"})
    return rows


def format_rows(rows) -> str:
    lines = [f"{'benchmark':70s} {'base ms':>9} {'new ms':>9} {'ratio':>6} {'norm':>6} "
             f"{'p':>7}  verdict"]
    for r in rows:
        lines.append(f"{r['name'][:70]:70s} {r['base_ms']:9.2f} {r['new_ms']:9.2f} "
                     f"{r['ratio']:6.2f} {r['normalized']:6.2f} {r['p']:7.1e}  {r['verdict']}")
    return "\n".join(lines)


def bench(save_baseline=False, do_compare=False, threshold=0.2, alpha=0.01, rounds=9,
          warmup=2, select=None, heavy=False, root: Path = ROOT, baseline_of: str | None = None,
          env_extra=None):
    """The whole workflow; returns (summary dict, exit status)."""
    fp = device_fingerprint()
    dev = device_id(fp)
    stamp = datetime.now(timezone.utc).strftime("%Y%m%d-%H%M%S")
    out = Path(root) / dev / f"{stamp}.json"
    rc = run_benchmarks(out, rounds, warmup, select, heavy, env_extra)
    if rc not in (0,) or not out.exists():
        raise RuntimeError(f"the benchmark run failed (pytest exit {rc}); see its output")
    doc = json.loads(out.read_text())
    doc["dropbench_device"] = fp
    out.write_text(json.dumps(doc, indent=1))
    summary = {"run": str(out), "device": fp, "device_id": dev}
    status = 0
    base_dir = Path(root) / (baseline_of or dev)
    baseline = base_dir / "baseline.json"
    if do_compare:
        if not baseline.exists():
            raise InputError("--compare", f"no baseline for this device ({dev}: {fp['cpu']}, "
                             f"{fp['gl']}); make one with --save-baseline")
        base_fp = json.loads(baseline.read_text()).get("dropbench_device")
        if base_fp != fp:
            raise InputError("--compare", "the baseline was measured on another device "
                             f"({base_fp}) than this one ({fp}); timings of different "
                             "devices are not comparable -- save a baseline here")
        b, n = load_run(baseline), load_run(out)
        rows = compare(b, n, threshold, alpha)
        summary.update(rows=rows, threshold=threshold, alpha=alpha,
                       control_ratio=(n[CONTROL]["median"] / b[CONTROL]["median"]
                                      if CONTROL in b and CONTROL in n else None))
        status = 1 if any(r["verdict"] == "REGRESSION" for r in rows) else 0
    if save_baseline:
        base_dir.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(out, baseline)
        summary["baseline"] = str(baseline)
    return summary, status
