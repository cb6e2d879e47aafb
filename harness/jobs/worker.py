"""Worker process: reads one job (JSON) on stdin, or {"batch": [job, ...]}, runs it, exits 0;
any crash, abort or hang is seen by the parent as a failed entry with its reason (see
isolate.run_isolated and run_batch).

DROPBENCH_FAULT=BACKEND:KIND (KIND abort | hang | exit) makes the worker fail on purpose
for that backend: the tests use it to show a sweep survives a crashing backend."""
import json
import os
import sys
import time

from scenes import InputError


def _inject(backend: str):
    target, _, kind = os.environ.get("DROPBENCH_FAULT", "").partition(":")
    if target != backend:
        return
    if kind == "abort":
        os.abort()
    if kind == "hang":
        time.sleep(3600)
    if kind == "exit":
        sys.exit(9)


def _die_with_parent():
    """Linux: SIGKILL this process when the parent that started it dies (a SIGKILLed run
    must not leave its render running)."""
    parent = os.environ.get("DROPBENCH_PARENT_PID")
    if not parent or not sys.platform.startswith("linux"):
        return
    import ctypes
    import signal
    PR_SET_PDEATHSIG = 1
    try:
        ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, signal.SIGKILL)
    except (OSError, AttributeError):
        return
    if os.getppid() != int(parent):          # the parent died before prctl took effect
        sys.exit(1)


def main():
    _die_with_parent()
    job = json.loads(sys.stdin.read())
    from harness.jobs import isolate, render
    for j in job.get("batch", [job]):          # a batch: one line after each finished job
        _inject(j["backend"])
        try:
            render.run(j)
        except InputError as e:
            print(f"error: {e}", file=sys.stderr)
            sys.exit(2)
        if "batch" in job:
            print(isolate.DONE, flush=True)


if __name__ == "__main__":
    main()
