"""Worker process: reads one job (JSON) on stdin, runs it, exits 0; any crash, abort or
hang is seen by the parent as a failed entry with its reason (see isolate.run_isolated)."""
import json
import sys

from scenes import InputError


def main():
    job = json.loads(sys.stdin.read())
    from . import render_job
    try:
        render_job.run(job)
    except InputError as e:
        print(f"error: {e}", file=sys.stderr)
        sys.exit(2)


if __name__ == "__main__":
    main()
