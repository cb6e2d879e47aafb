"""Worker process: reads one job (JSON) on stdin, runs it, exits 0; any crash, abort or
hang is seen by the parent as a failed entry with its reason (see isolate.run_isolated).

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


def main():
    job = json.loads(sys.stdin.read())
    _inject(job["backend"])
    from . import render_job
    try:
        render_job.run(job)
    except InputError as e:
        print(f"error: {e}", file=sys.stderr)
        sys.exit(2)


if __name__ == "__main__":
    main()
