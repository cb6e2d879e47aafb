"""On-disk cache of ground-truth images, keyed by a content hash of the scene, the settings
that change the image, and the renderer's identity (e.g. Mitsuba version and variant). A hit
is reported as a hit, never as a measured time.

Every entry carries a manifest (size and SHA-256 of each file), checked on every lookup: a
truncated, zeroed or otherwise changed entry is dropped with a one-line warning and rendered
again, never served."""
from __future__ import annotations

import hashlib
import json
import os
import shutil
import sys
from pathlib import Path

import numpy as np

from harness.jobs import output

NOT_IMAGE_SETTINGS = ("warmup", "frames")
MANIFEST = "manifest.json"


def root() -> Path:
    return Path(os.environ.get("DROPBENCH_GT_CACHE", "results/gt-cache"))


def key(scene, backend: str, settings: dict, identity: dict) -> str:
    s = {k: v for k, v in settings.items() if k not in NOT_IMAGE_SETTINGS}
    blob = json.dumps({"scene": scene.content_hash(), "backend": backend, "settings": s,
                       "identity": identity}, sort_keys=True, default=str)
    return hashlib.sha256(blob.encode()).hexdigest()[:24]


def _digest(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _manifest(folder: Path) -> dict:
    return {f.name: {"size": f.stat().st_size, "sha256": _digest(f)}
            for f in sorted(folder.iterdir()) if f.is_file() and f.name != MANIFEST}


def _damage(d: Path) -> str | None:
    """Why entry d cannot be served, or None when it is intact."""
    try:
        want = json.loads((d / MANIFEST).read_text())
    except FileNotFoundError:
        return "no manifest"
    except (OSError, ValueError):
        return "unreadable manifest"
    for name in ("run.json", "image.npy"):
        if name not in want:
            return f"manifest lacks {name}"
    for name, w in want.items():
        f = d / name
        if not f.is_file():
            return f"{name} missing"
        if f.stat().st_size != w.get("size"):
            return f"{name} truncated or grown ({f.stat().st_size} bytes, stored {w.get('size')})"
        if _digest(f) != w.get("sha256"):
            return f"{name} changed since it was stored"
    return None


def _drop(d: Path, why: str) -> None:
    print(f"warning: GT cache entry {d} is damaged ({why}); rendering it again",
          file=sys.stderr)
    bad = d.with_name(f".{d.name}.bad{os.getpid()}")
    try:
        os.replace(d, bad)
        shutil.rmtree(bad, ignore_errors=True)
    except OSError:
        shutil.rmtree(d, ignore_errors=True)


def lookup(k: str) -> Path | None:
    d = root() / k
    if not d.is_dir():
        return None
    why = _damage(d)
    if why is not None:
        _drop(d, why)
        return None
    return d


def _storable(out_dir: Path) -> bool:
    """Only a finished, plausible render goes into the cache (an all-zero or non-finite image
    is a fault to look at, not a reference to reuse)."""
    try:
        json.loads((out_dir / "run.json").read_text())
        img = np.load(out_dir / "image.npy")
    except (OSError, ValueError):
        return False
    return bool(np.isfinite(img).all() and np.any(img != 0))


def store(k: str, out_dir: Path) -> None:
    """Copy a finished job folder into the cache (atomically: copy, then rename; a failed
    copy leaves nothing behind)."""
    out_dir, dst = Path(out_dir), root() / k
    if dst.exists() or not _storable(out_dir):
        return
    tmp = root() / f".{k}.tmp{os.getpid()}"
    try:
        shutil.copytree(out_dir, tmp, dirs_exist_ok=True)
        output.write_json(tmp / MANIFEST, _manifest(tmp))
        os.replace(tmp, dst)
    except OSError as e:
        if dst.exists():            # another process stored the same entry first
            return
        print(f"warning: could not store GT cache entry {dst} ({e.strerror or e})",
              file=sys.stderr)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def restore(hit: Path, out_dir: Path) -> dict:
    """Copy the cached files to out_dir and mark run.json as a cache hit."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    for f in hit.iterdir():
        if f.name not in ("run.json", MANIFEST):
            shutil.copy2(f, out_dir / f.name)
    r = json.loads((hit / "run.json").read_text())
    r.update(cache_hit=True, cached_from=str(hit), measured_frame_ms=r.get("frame_ms"),
             frame_ms=None, frame_ms_iqr=None, droplets_per_s=None)
    output.write_json(out_dir / "run.json", r)
    return r
