"""Asking code in its own subprocess: a backend's available(), a driver probe. A broken
driver or libLLVM can abort the process that loads it, so it takes only its probe down."""
from __future__ import annotations

import json
import subprocess
import sys

BACKEND_PROBE = r"""
import json, sys
from backends.base import load_backend
ok, why = load_backend(sys.argv[1]).available()
print(json.dumps({"ok": bool(ok), "why": str(why)}))
"""


def start_probe(code, *args):
    return subprocess.Popen([sys.executable, "-c", code, *args], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)


def result(p, timeout=180) -> dict:
    try:
        out, err = p.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        p.kill()
        p.communicate()
        return {"error": f"timed out after {timeout} s"}
    lines = [ln for ln in out.splitlines() if ln.startswith("{")]
    if p.returncode != 0 or not lines:
        tail = " | ".join(ln for ln in err.strip().splitlines()[-2:])
        return {"error": f"probe died (status {p.returncode}): {tail or 'no output'}"}
    return json.loads(lines[-1])


def probe(code, *args, timeout=180):
    return result(start_probe(code, *args), timeout)


_KNOWN: dict = {}      # name -> answer: a backend's availability holds for the process


def probe_backends(names) -> dict:
    """name -> (ok, device string or why not): each backend's available(), run concurrently
    in subprocesses (a driver that aborts takes only its probe down), once per process."""
    procs = {n: start_probe(BACKEND_PROBE, n) for n in dict.fromkeys(names) if n not in _KNOWN}
    for n, p in procs.items():
        r = result(p)
        _KNOWN[n] = (r["ok"], r["why"]) if "ok" in r else (False, r["error"])
    return {n: _KNOWN[n] for n in names}
