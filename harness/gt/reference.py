"""A point's reference: a converging GT request in; its estimate written as an ordinary GT
entry ('gt'), the convergence record and whether the reference converged out."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from backends.base import reference_name
from harness.gt import converge
from harness.jobs import output
from harness.score import droplet_metrics, metrics

# droplet-region noise-floor SSIM a reference must reach to count as converged
GT_TARGET = converge.DEFAULTS["target"]
# the keys of a converging GT request that are not Mitsuba settings
CONVERGE_KEYS = ("target", "estimator", "shard_spp", "max_spp", "time_budget_s", "resources")
MOM_MAX_BIAS = 0.02      # a median-of-means further than this from the mean is not a reference


def mom_bias(r) -> float | None:
    """Coverage-weighted droplet luminance of the median-of-means over the mean's, minus 1
    (it discards glint energy: -2 % at tire spray 10^4, -15 % at 10^5)."""
    if r.get("median_of_means") is None or r.get("coverage") is None:
        return None
    w = np.clip(r["coverage"], 0, 1)
    mean = float((droplet_metrics.luminance(r["mean"]) * w).sum())
    return float((droplet_metrics.luminance(r["median_of_means"]) * w).sum()) / mean - 1 \
        if mean > 0 else None


def converging_gt(ref, gt: dict, point_dir: Path, timeout_s, progress=None, client=None):
    """The GT as shards until its noise floor reaches gt['target'] (harness.gt.converge); the
    estimate (mean or median-of-means) is written as an ordinary GT entry, 'gt'. Returns
    ([entry], the convergence record, the floor between the shards' halves)."""
    mi = {k: v for k, v in gt.items() if k not in CONVERGE_KEYS}
    r = converge.converge(ref, mi, Path(point_dir) / "gt-shards", gt["target"],
                          *(gt.get(k, converge.DEFAULTS[k])
                            for k in ("shard_spp", "max_spp", "time_budget_s", "estimator")),
                          client=client, timeout_s=timeout_s, resources=gt.get("resources"))
    d = Path(point_dir) / "gt"
    bias = mom_bias(r)
    used, note = r["estimator"], None
    if used == "mom" and bias is not None and abs(bias) > MOM_MAX_BIAS:
        used = "mean"
        note = (f"median-of-means refused as the reference: its droplet radiance is "
                f"{100 * bias:+.1f} % off the mean (more than {100 * MOM_MAX_BIAS:g} %); "
                "the plain mean is used")
    est = r["mean"] if used == "mean" else r["median_of_means"]
    output.write_npy(d / "image.npy", est.astype(np.float32))
    output.write_npy(d / "variance.npy", r["variance"].astype(np.float32))
    output.write_png(d / "image.png", metrics.tonemap(est))
    first = json.loads((Path(r["dirs"][0]) / "run.json").read_text())
    if (Path(r["dirs"][0]) / "coverage.npy").exists():
        output.write_npy(d / "coverage.npy", np.load(Path(r["dirs"][0]) / "coverage.npy"))
    rel = [str(Path(x).resolve().relative_to(Path(point_dir).resolve())) for x in r["dirs"]]
    cached = sum(bool(json.loads((Path(x) / "run.json").read_text()).get("cache_hit"))
                 for x in r["dirs"])
    entry = {"status": "ok", "backend": reference_name(), "dir": "gt", "device": first.get("device"),
             "settings": {**first["settings"], "spp": r["spp"], "seed": None},
             "shards": r["shards"], "shard_dirs": rel, "seconds": r["seconds"],
             "cached_shards": cached, "cache_hit": cached == r["shards"]}
    if progress:
        progress(reference_name(), entry)
    conv = {k: r[k] for k in ("converged", "target", "estimator", "spp", "shards", "seconds",
                              "history", "standard_error")}
    conv.update(mom_bias=bias, estimator_used=used, estimator_note=note)
    floor = {k: r["floor"][k] for k in ("ssim", "ssim_droplets")} if r["floor"] else None
    if used != r["estimator"] and r["floor"]:
        # the reference is the mean now: its floor (tracked each round) decides convergence
        f = r["floor"].get("ssim_droplets_mean")
        floor = {"ssim": None, "ssim_droplets": f}
        conv["converged"] = f is not None and f >= r["target"]
    return [entry], conv, floor


def gt_status(gt: dict, conv: dict | None, floor: dict | None, entries=()) -> dict:
    """Did the reference converge? A fixed-spp GT counts as converged when its seed-vs-seed
    floor reaches GT_TARGET. 'sun': how its renders estimated the sun through the first
    droplet (the Mitsuba setting: 'nee' or 'pathtraced')."""
    f = (floor or {}).get("ssim_droplets")
    if f is None:
        f = (floor or {}).get("ssim")
    sun = next((e["settings"].get("sun") for e in entries if e.get("settings")), None)
    if conv is not None:
        return {"mode": "converge", **{k: v for k, v in conv.items() if k != "history"},
                "floor_droplets": f, "sun": sun}
    return {"mode": "fixed", "spp": gt.get("spp"), "target": GT_TARGET, "estimator": "mean",
            "floor_droplets": f, "converged": f is not None and f >= GT_TARGET, "sun": sun}
