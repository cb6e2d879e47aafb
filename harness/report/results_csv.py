"""results.csv beside every summary.json / sweep.json: one row per point x backend, tidy —
grid values as `grid.KEY`, the backend's settings as `set.KEY`, every scalar metric as
`metric.KEY`, timings and counts, and the point's reference figures — so
`pandas.read_csv(".../results.csv")` is the whole table."""
from __future__ import annotations

import csv
import io
from pathlib import Path

from harness.jobs import output

TIMINGS = ("frame_ms", "frame_ms_iqr", "prepare_ms", "droplets_per_s", "peak_rss_mib")
# abuffer_dropped: fragments a full A-buffer could not keep (the image lacks them)
COUNTS = ("droplets", "primitives", "layers_used", "abuffer_dropped")


def _scalar(v) -> bool:
    return isinstance(v, (int, float, str, bool)) or v is None


def rows(points: list[dict]) -> list[dict]:
    out = []
    for p in points:
        scene = p.get("scene")
        base = {"point": p.get("dir", "."),
                "scene": scene.get("id") if isinstance(scene, dict) else scene,
                **{f"grid.{k}": v for k, v in (p.get("values") or {}).items()},
                "gt.spp": (p.get("gt_status") or {}).get("spp"),
                "gt.sun": (p.get("gt_status") or {}).get("sun"),
                "gt.converged": (p.get("gt_status") or {}).get("converged"),
                "gt.floor_ssim_cov": (p.get("floor") or {}).get("ssim_cov"),
                "gt.floor_converges": (p.get("floor") or {}).get("converges"),
                "null.ssim_cov": (p.get("null") or {}).get("ssim_cov")}
        for name, e in p.get("entries", {}).items():
            row = {**base, "backend": name, "status": e.get("status"),
                   "reason": e.get("reason", ""), "device": e.get("device", ""),
                   "cache_hit": bool(e.get("cache_hit", False)),
                   "shared_from": e.get("shared_from", "")}     # a render of another point
            row.update({f"set.{k}": v for k, v in (e.get("settings") or {}).items()
                        if _scalar(v)})
            row.update({f"metric.{k}": v for k, v in (e.get("metrics") or {}).items()
                        if _scalar(v)})
            row.update({k: e.get(k) for k in TIMINGS})
            row.update({f"stage_ms.{k}": v for k, v in (e.get("stages_ms") or {}).items()})
            row.update({f"count.{k}": (e.get("counts") or {}).get(k) for k in COUNTS})
            out.append(row)
    return out


def write(path: Path, points: list[dict]) -> Path:
    table = rows(points)
    columns = list(dict.fromkeys(k for r in table for k in r))    # first-seen order
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=columns, lineterminator="\n")
    w.writeheader()
    w.writerows(table)
    output.write_text(path, buf.getvalue())
    return Path(path)
