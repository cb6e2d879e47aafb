"""Run a render job in a worker subprocess with a time limit. The worker dies with its parent
(harness.jobs.worker asks the kernel for that), and an interrupted parent kills it on the way out
(subprocess.run does on any exception), so no render outlives the command that started it."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
from pathlib import Path


TIMEOUT_S = 1800          # a backend render that takes longer counts as failed (--timeout)


def run_isolated(job: dict, timeout_s: float = TIMEOUT_S) -> dict:
    """Returns run.json's content (a list of them for a job of 'shards'), or {'status':
    'failed', 'reason': ...}."""
    if "shards" in job:
        job = {**job, "shards": [{**sh, "out": str(Path(sh["out"]).resolve())}
                                 for sh in job["shards"]]}
    else:
        job = {**job, "out": str(Path(job["out"]).resolve())}
    job["scene"] = str(Path(job["scene"]).resolve())
    env = dict(os.environ)
    env.setdefault("PYTHONUNBUFFERED", "1")
    env["DROPBENCH_PARENT_PID"] = str(os.getpid())       # the worker dies with this process
    try:
        p = subprocess.run([sys.executable, "-m", "harness.jobs.worker"], input=json.dumps(job),
                           capture_output=True, text=True, timeout=timeout_s, env=env)
    except subprocess.TimeoutExpired:
        return {"status": "failed", "backend": job["backend"],
                "reason": f"timed out after {timeout_s:g} s"}
    if p.returncode != 0:
        tail = [ln for ln in p.stderr.strip().splitlines() if ln.strip()][-3:]
        if p.returncode < 0:
            why = f"killed by signal {signal.Signals(-p.returncode).name}"
        else:
            why = f"exit status {p.returncode}"
        return {"status": "failed", "backend": job["backend"],
                "reason": f"{why}: {' | '.join(tail) or 'no output'}"}
    if "shards" in job:
        return [json.loads((Path(sh["out"]) / "run.json").read_text()) for sh in job["shards"]]
    return json.loads((Path(job["out"]) / "run.json").read_text())
