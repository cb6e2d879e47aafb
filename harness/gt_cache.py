"""On-disk cache of ground-truth images, keyed by a content hash of the scene, the settings
that change the image, and the renderer's identity (e.g. Mitsuba version and variant). A hit
is reported as a hit, never as a measured time."""
from __future__ import annotations

import hashlib
import json
import os
import shutil
from pathlib import Path

from . import output

NOT_IMAGE_SETTINGS = ("warmup", "frames")


def root() -> Path:
    return Path(os.environ.get("DROPBENCH_GT_CACHE", "results/gt-cache"))


def key(scene, backend: str, settings: dict, identity: dict) -> str:
    s = {k: v for k, v in settings.items() if k not in NOT_IMAGE_SETTINGS}
    blob = json.dumps({"scene": scene.content_hash(), "backend": backend, "settings": s,
                       "identity": identity}, sort_keys=True, default=str)
    return hashlib.sha256(blob.encode()).hexdigest()[:24]


def lookup(k: str) -> Path | None:
    d = root() / k
    return d if (d / "run.json").exists() and (d / "image.npy").exists() else None


def store(k: str, out_dir: Path) -> None:
    """Copy a finished job folder into the cache (atomically: copy, then rename)."""
    dst = root() / k
    if dst.exists():
        return
    tmp = root() / f".{k}.tmp{os.getpid()}"
    shutil.copytree(out_dir, tmp, dirs_exist_ok=True)
    try:
        os.replace(tmp, dst)
    except OSError:
        shutil.rmtree(tmp, ignore_errors=True)


def restore(hit: Path, out_dir: Path) -> dict:
    """Copy the cached files to out_dir and mark run.json as a cache hit."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    for f in hit.iterdir():
        if f.name != "run.json":
            shutil.copy2(f, out_dir / f.name)
    r = json.loads((hit / "run.json").read_text())
    r.update(cache_hit=True, cached_from=str(hit), measured_frame_ms=r.get("frame_ms"),
             frame_ms=None, frame_ms_iqr=None, droplets_per_s=None)
    output.write_json(out_dir / "run.json", r)
    return r
