"""`dropbench bench`: the regression workflow over tests/benchmarks (pytest-benchmark).

Two ways to use it. `--against REF` (harness.regress.ab): this checkout against a git revision,
interleaved in one sitting, decided on paired ratios — the one to trust on a shared or noisy
machine. `--save-baseline` / `--compare`: a run saved under results/bench/<device>/<time>.json,
compared back to back with this device's baseline (baselines are kept per device fingerprint:
CPU model, GL renderer, Mitsuba variant; asked to compare across devices, the command refuses).
There a benchmark is a regression when its median is slower beyond the threshold AND a
one-sided Mann-Whitney U test on the same raw round times says so (p < alpha), as asv does;
a rounds/alpha pair that cannot reach p < alpha is refused. The control benchmark (fixed CPU
work) is reported, not divided out: its ratio on unchanged code swung 0.5x-12.9x between runs
here, more than the benchmarks it was meant to steady. Every run also stores each benchmark's
image (a hash and a downsampled copy): an image that differs from the baseline's is reported as
"image changed" apart from speed (`--accept-image` takes it). Every run is kept in
results/bench/<device>/history/, which `--history` draws."""
from __future__ import annotations

import hashlib
import json
import math
import os
import shutil
import subprocess
import sys
from datetime import datetime, timezone
from pathlib import Path

import numpy as np

from scenes import InputError
from harness.jobs import fingerprint
from harness.regress import history
from harness.score import metrics

ROOT = Path("results/bench")
REPO = Path(__file__).resolve().parents[2]     # the benchmarks live in its tests/
CONTROL = "test_control"
IMAGE_SSIM = 0.999      # below this an image counts as changed (same code: 1.0 here, bit-exact)


def device_fingerprint() -> dict:
    """What the figures depend on: the CPU, the GL device and the reference's device (keys
    'gl' and 'mitsuba' kept as they are, so saved baselines still match)."""
    from backends.base import reference_name
    from harness.jobs.probe import probe_backends
    ref = reference_name()
    probes = probe_backends(["gl-tess", ref])
    return {"cpu": fingerprint.cpu_model(),
            **{k: why if ok else None for k, (ok, why) in
               (("gl", probes["gl-tess"]), ("mitsuba", probes[ref]))}}


def device_id(fp: dict) -> str:
    return hashlib.sha1(json.dumps(fp, sort_keys=True).encode()).hexdigest()[:12]


def run_benchmarks(out_json: Path, rounds: int, warmup: int, select: str | None,
                   heavy: bool, env_extra: dict | None = None, repo: Path = REPO,
                   python: str = sys.executable, log: Path | None = None) -> int:
    """pytest over repo's tests/benchmarks in its own process; its output goes to `log`
    (or to stderr), never to stdout (which --json keeps for one document)."""
    out_json.parent.mkdir(parents=True, exist_ok=True)
    cmd = [python, "-m", "pytest", "tests/benchmarks", "-q", "-p", "no:cacheprovider",
           "--benchmark-enable", "--benchmark-only", f"--benchmark-json={out_json.resolve()}",
           "--benchmark-save-data", "--benchmark-disable-gc", "-o", "addopts=", "-p", "no:xdist",
           "-p", "no:hypothesispytest"]     # no benchmark uses it; its import is 1 s a run
    if not heavy:
        cmd += ["-m", "not heavy"]
    if select:
        cmd += ["-k", select]
    # one process, timed alone: not a worker of a parallel test run that started it
    env = {k: v for k, v in os.environ.items() if not k.startswith("PYTEST_XDIST")}
    env.update(DROPBENCH_BENCH_ROUNDS=str(rounds), DROPBENCH_BENCH_WARMUP=str(warmup),
               **(env_extra or {}))
    if log is None:
        return subprocess.call(cmd, env=env, cwd=repo, stdout=sys.stderr)
    with open(log, "w") as f:
        return subprocess.call(cmd, env=env, cwd=repo, stdout=f, stderr=subprocess.STDOUT)


def min_p(rounds: int) -> float:
    """The smallest one-sided Mann-Whitney p of `rounds` against `rounds` samples."""
    return 1.0 / math.comb(2 * rounds, rounds)


def check_power(rounds: int, alpha: float):
    if min_p(rounds) >= alpha:
        need = next(n for n in range(2, 100) if min_p(n) < alpha)
        raise InputError("--rounds", f"{rounds} rounds against {rounds} can never reach "
                         f"p < {alpha:g} (the smallest Mann-Whitney p is "
                         f"{min_p(rounds):.3g}); use --rounds {need} or more, or a larger "
                         "--alpha")


def load_run(path: Path) -> dict:
    doc = json.loads(Path(path).read_text())
    return {b["name"]: {"data": list(b["stats"].get("data") or []),
                        "median": b["stats"]["median"], "extra": b.get("extra_info", {})}
            for b in doc["benchmarks"]}


def compare(base: dict, new: dict, threshold: float = 0.2, alpha: float = 0.01) -> list:
    """One row per benchmark in both runs: the median ratio new/base and the Mann-Whitney p
    of the same raw round times the threshold is applied to, and the verdict."""
    from scipy.stats import mannwhitneyu
    rows = []
    for name in sorted(set(base) & set(new) - {CONTROL}):
        b, n = base[name], new[name]
        ratio = n["median"] / b["median"]
        enough = len(b["data"]) >= 2 and len(n["data"]) >= 2
        p = float(mannwhitneyu(n["data"], b["data"], alternative="greater").pvalue) \
            if enough else 1.0
        slower = ratio > 1 + threshold and p < alpha
        faster = enough and ratio < 1 / (1 + threshold) and float(
            mannwhitneyu(n["data"], b["data"], alternative="less").pvalue) < alpha
        rows.append({"name": name, "base_ms": b["median"] * 1e3, "new_ms": n["median"] * 1e3,
                     "ratio": ratio, "p": p,
                     "ssim_base": b["extra"].get("ssim_droplets"),
                     "ssim_new": n["extra"].get("ssim_droplets"),
                     "verdict": "REGRESSION" if slower else "faster" if faster else "same"})
    return rows


def format_rows(rows) -> str:
    lines = [f"{'benchmark':70s} {'base ms':>9} {'new ms':>9} {'ratio':>6} {'p':>7}  verdict"
             "  image"]
    for r in rows:
        lines.append(f"{r['name'][:70]:70s} {r['base_ms']:9.2f} {r['new_ms']:9.2f} "
                     f"{r['ratio']:6.2f} {r['p']:7.1e}  {r['verdict']:10s} "
                     f"{r.get('image', '')}")
    return "\n".join(lines)


def image_rows(rows, base_imgs: Path, new_imgs: Path, base: dict, new: dict):
    """Mark each row's image against the baseline's (harness.regress.bench.image_ssim)."""
    for r in rows:
        a = new_imgs / str(new[r["name"]]["extra"].get("image", ""))
        b = base_imgs / str(base[r["name"]]["extra"].get("image", ""))
        ss = image_ssim(a, b)
        r["image_ssim"] = ss
        r["image"] = "not stored" if ss is None else "changed" if ss < IMAGE_SSIM else "same"


def image_ssim(a: Path, b: Path) -> float | None:
    """SSIM between two benchmarks' stored images (their downsampled copies), 1.0 when the
    full images hash alike; None where either side stored none."""
    if not (a.is_file() and b.is_file()):
        return None
    za, zb = np.load(a), np.load(b)
    if str(za["sha256"]) == str(zb["sha256"]):
        return 1.0
    x, y = za["small"].astype(np.float64), zb["small"].astype(np.float64)
    if x.shape != y.shape:
        return 0.0
    return metrics.ssim(x, y)[0]


def bench(save_baseline=False, do_compare=False, threshold=0.2, alpha=0.01, rounds=9,
          warmup=2, select=None, heavy=False, root: Path = ROOT, baseline_of: str | None = None,
          env_extra=None, accept_image=False, log=None):
    """The baseline workflow; returns (summary dict, exit status: 1 on a regression or, unless
    accept_image, an image that changed)."""
    if do_compare:
        check_power(rounds, alpha)
    fp = device_fingerprint()
    dev = device_id(fp)
    stamp = datetime.now(timezone.utc).strftime("%Y%m%d-%H%M%S")
    out = Path(root) / dev / f"{stamp}.json"
    imgs = out.with_suffix("")
    rc = run_benchmarks(out, rounds, warmup, select, heavy,
                        {**(env_extra or {}), "DROPBENCH_BENCH_IMAGES": str(imgs)},
                        log=log or out.with_suffix(".log"))
    if rc not in (0,) or not out.exists():
        raise RuntimeError(f"the benchmark run failed (pytest exit {rc}); its output: "
                           f"{log or out.with_suffix('.log')}")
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
        image_rows(rows, base_dir / "baseline-images", imgs, b, n)
        summary.update(rows=rows, threshold=threshold, alpha=alpha,
                       control_ratio=(n[CONTROL]["median"] / b[CONTROL]["median"]
                                      if CONTROL in b and CONTROL in n else None))
        changed = [r["name"] for r in rows if r["image"] == "changed"]
        status = 1 if any(r["verdict"] == "REGRESSION" for r in rows) or \
            (changed and not accept_image) else 0
        if changed and accept_image:
            _keep_images(imgs, base_dir / "baseline-images", b, n, changed)
            summary["accepted_images"] = changed
    if save_baseline:
        base_dir.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(out, baseline)
        if (base_dir / "baseline-images").exists():
            shutil.rmtree(base_dir / "baseline-images")
        if imgs.is_dir():
            shutil.copytree(imgs, base_dir / "baseline-images")
        summary["baseline"] = str(baseline)
    summary["history"] = str(history.record(Path(root) / dev, load_run(out), stamp))
    return summary, status


def _keep_images(imgs: Path, dest: Path, base: dict, new: dict, names):
    """--accept-image: the new images of `names` become the baseline's."""
    doc = json.loads((dest.parent / "baseline.json").read_text())
    for b in doc["benchmarks"]:
        if b["name"] in names:
            f = new[b["name"]]["extra"].get("image")
            if f:
                shutil.copyfile(imgs / f, dest / f)
                b.setdefault("extra_info", {})["image"] = f
    (dest.parent / "baseline.json").write_text(json.dumps(doc, indent=1))

