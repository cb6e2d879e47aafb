"""Run render jobs in a worker subprocess with a time limit. The worker dies with its parent
(harness.jobs.worker asks the kernel for that), and an interrupted parent kills it on the way out
(subprocess.run does on any exception, run_batch too), so no render outlives the command that
started it."""
from __future__ import annotations

import json
import os
import queue
import signal
import subprocess
import sys
import tempfile
import threading
from pathlib import Path


TIMEOUT_S = 1800          # a backend render that takes longer counts as failed (--timeout)
DONE = "dropbench-job-done"     # a batch worker's line after each finished job


def _resolved(job: dict) -> dict:
    if "shards" in job:
        job = {**job, "shards": [{**sh, "out": str(Path(sh["out"]).resolve())}
                                 for sh in job["shards"]]}
    else:
        job = {**job, "out": str(Path(job["out"]).resolve())}
    return {**job, "scene": str(Path(job["scene"]).resolve())}


def _env() -> dict:
    env = dict(os.environ)
    env.setdefault("PYTHONUNBUFFERED", "1")
    env["DROPBENCH_PARENT_PID"] = str(os.getpid())       # the worker dies with this process
    return env


def _failed(job: dict, returncode: int, stderr: str) -> dict:
    tail = [ln for ln in stderr.strip().splitlines() if ln.strip()][-3:]
    if returncode < 0:
        why = f"killed by signal {signal.Signals(-returncode).name}"
    else:
        why = f"exit status {returncode}"
    return {"status": "failed", "backend": job["backend"],
            "reason": f"{why}: {' | '.join(tail) or 'no output'}"}


def _timed_out(job: dict, timeout_s: float) -> dict:
    return {"status": "failed", "backend": job["backend"],
            "reason": f"timed out after {timeout_s:g} s"}


def _records(job: dict):
    if "shards" in job:
        return [json.loads((Path(sh["out"]) / "run.json").read_text()) for sh in job["shards"]]
    return json.loads((Path(job["out"]) / "run.json").read_text())


def run_isolated(job: dict, timeout_s: float = TIMEOUT_S) -> dict:
    """Returns run.json's content (a list of them for a job of 'shards'), or {'status':
    'failed', 'reason': ...}."""
    job = _resolved(job)
    try:
        p = subprocess.run([sys.executable, "-m", "harness.jobs.worker"], input=json.dumps(job),
                           capture_output=True, text=True, timeout=timeout_s, env=_env())
    except subprocess.TimeoutExpired:
        return _timed_out(job, timeout_s)
    if p.returncode != 0:
        return _failed(job, p.returncode, p.stderr)
    return _records(job)


def run_batch(jobs: list, timeout_s: float = TIMEOUT_S, each=None) -> list:
    """Jobs one after another in one worker (one interpreter and one backend import for all:
    a point's references), each with its own time limit: what run_isolated returns, per job,
    also given to each(index, result) as it finishes. The job that crashes, fails or hangs
    the worker gets run_isolated's failure; those after it run each in a worker of its own."""
    out = []

    def finish(r):
        out.append(r)
        if each:
            each(len(out) - 1, r)

    jobs = [_resolved(j) for j in jobs]
    if len(jobs) < 2:
        for j in jobs:
            finish(run_isolated(j, timeout_s))
        return out
    with tempfile.TemporaryFile("w+") as err:
        p = subprocess.Popen([sys.executable, "-m", "harness.jobs.worker"], stdin=subprocess.PIPE,
                             stdout=subprocess.PIPE, stderr=err, text=True, env=_env())
        lines: queue.Queue = queue.Queue()
        threading.Thread(target=lambda: [*map(lines.put, p.stdout), lines.put(None)],
                         daemon=True).start()
        try:
            p.stdin.write(json.dumps({"batch": jobs}))
            p.stdin.close()
        except BrokenPipeError:
            pass
        hung = False
        try:
            while len(out) < len(jobs):
                try:
                    line = lines.get(timeout=timeout_s)
                except queue.Empty:
                    hung = True
                    break
                if line is None:
                    break
                if line.strip() == DONE:
                    finish(_records(jobs[len(out)]))
        finally:
            if p.poll() is None and len(out) < len(jobs):
                p.kill()
            try:
                returncode = p.wait(timeout=timeout_s)       # a worker stuck on its way out
            except subprocess.TimeoutExpired:
                p.kill()
                returncode = p.wait()
        err.seek(0)
        stderr = err.read()
    if len(out) < len(jobs):
        stuck = jobs[len(out)]
        finish(_timed_out(stuck, timeout_s) if hung else _failed(stuck, returncode, stderr))
        for j in jobs[len(out):]:
            finish(run_isolated(j, timeout_s))
    return out
