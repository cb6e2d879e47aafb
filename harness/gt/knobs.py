"""The ground truth's variance knobs, measured. The sun disk's angular radius and the droplet
roughness trade GT variance against the mismatch with the GL model. With the path-traced sun
(`--gt-set sun=pathtraced`) glints through droplets are found by BSDF sampling only, so their
variance grows as the disk's solid angle shrinks against the lobe width; with the default
`sun = nee` the sun through the first droplet is noise-free and the radius moves the mismatch
only. For each (radius, roughness)
the same scene is rendered as S GT shards and once by the GL backend; per point:

- variance: the droplet-region noise floor (SSIM between the two halves' estimates, plain
  mean and median-of-means) at the total spp, and the relative standard error of the
  droplet-region mean radiance;
- mismatch: droplet-region SSIM of GL against the GT (mean, and median-of-means), and the
  relative difference of the droplet-region mean radiance (noise-robust: a bias, not noise).

Both knobs change both images (GL's sun_model = physical traces the sun's disc; with
sun_model = paper the sun is a delta light there)."""
from __future__ import annotations

import csv
import dataclasses as dc
import json
import io as _io
import time
from pathlib import Path

import numpy as np

from scenes import InputError, io as scene_io
from harness.gt import converge
from harness.jobs import fingerprint
from harness.jobs import isolate
from harness.score import metrics
from harness.jobs import output


def knob_scene(scene, sun_deg: float, roughness: float):
    return dc.replace(scene, sun=dc.replace(scene.sun, angular_radius_deg=sun_deg),
                      material=dc.replace(scene.material, roughness=roughness))


def _region_mean(img, mask):
    return float(img[mask].mean())


DEFAULTS = {"shards": 12, "shard_spp": 32}


def measure_point(scene, out: Path, shards=DEFAULTS["shards"], shard_spp=DEFAULTS["shard_spp"],
                  gt=None, gl="gl-tess", client=None, timeout_s=converge.SHARD_TIMEOUT_S,
                  resources=None) -> dict:
    out = Path(out)
    spec = {"scene": str(scene_io.freeze(scene, out).resolve()), "scene_id": scene.id}
    gt = dict(gt or {})
    t0 = time.perf_counter()
    jobs = [converge.shard_job(spec, gt, 1000 + i, shard_spp, out / "gt", coverage=i == 0)
            for i in range(shards)]
    dirs = converge.run_shards(jobs, client, timeout_s, resources=resources)
    gt_s = time.perf_counter() - t0
    mask = metrics.droplet_mask(np.load(Path(dirs[0]) / "coverage.npy"))
    if not mask.any():
        raise InputError("scene", "no droplet covers a pixel of the coverage render, so there "
                         "is no droplet region to measure; raise --resolution or move closer")
    s = converge.load(dirs)
    mean = s.mean(axis=0)
    mom = converge.median_of_means(s)
    r = isolate.run_isolated({**spec, "backend": gl, "settings": {}, "out": str(out / gl)},
                             timeout_s)
    if r["status"] != "ok":
        raise RuntimeError(f"{gl} failed: {r.get('reason')}")
    img = np.load(out / gl / "image.npy").astype(np.float64)
    m_gt = _region_mean(mean, mask)
    se = converge.standard_error(s, mask)
    return {
        "sun_deg": scene.sun.angular_radius_deg, "roughness": scene.material.roughness,
        "spp": shards * shard_spp, "shards": shards, "gt_seconds": gt_s,
        "floor_mean": converge.noise_floor(s, mask, "mean")["ssim_droplets"],
        "floor_mom": converge.noise_floor(s, mask, "mom")["ssim_droplets"],
        "rel_stderr": se,
        "gl_ssim_mean": metrics.ssim(img, mean, mask)[1],
        "gl_ssim_mom": metrics.ssim(img, mom, mask)[1],
        "gl_mean_rel_diff": (_region_mean(img, mask) - m_gt) / m_gt,
        "mom_mean_rel_diff": (_region_mean(mom, mask) - m_gt) / m_gt,
        "mask_pixels": int(mask.sum()), "gl_device": r.get("device"),
        "gt_device": json.loads((Path(dirs[0]) / "run.json").read_text()).get("device"),
    }


def measure(scene, suns, roughs, out: Path, progress=None, **kw) -> list[dict]:
    rows = []
    for a in roughs:
        for r in suns:
            row = measure_point(knob_scene(scene, r, a), Path(out) / f"sun{r:g}-a{a:g}", **kw)
            rows.append(row)
            if progress:
                progress(row)
    return rows


FIELDS = ("sun_deg", "roughness", "spp", "gt_seconds", "floor_mean", "floor_mom", "rel_stderr",
          "gl_ssim_mean", "gl_ssim_mom", "gl_mean_rel_diff", "mom_mean_rel_diff")


def write(rows, out: Path, scene) -> None:
    out = Path(out)
    buf = _io.StringIO()
    w = csv.DictWriter(buf, FIELDS, extrasaction="ignore")
    w.writeheader()
    w.writerows(rows)
    output.write_text(out / "knobs.csv", buf.getvalue())
    output.write_json(out / "knobs.json", {"scene": scene.id, "source": scene.source,
                                           "resolution": list(scene.camera.resolution),
                                           "machine": fingerprint.machine(), "rows": rows})
    plot(rows, out / "knobs.png")


def plot(rows, path: Path) -> None:
    """Three panels against roughness, one line per sun radius: variance, then mismatch."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(1, 3, figsize=(13, 3.8))
    for r_sun in sorted({r["sun_deg"] for r in rows}):
        sel = sorted((r for r in rows if r["sun_deg"] == r_sun), key=lambda r: r["roughness"])
        x = [r["roughness"] for r in sel]
        kw = {"marker": "o", "label": f"sun {r_sun:g}°", "alpha": 0.8}
        ax[0].plot(x, [1 - r["floor_mean"] for r in sel], **kw)
        ax[1].plot(x, [1 - r["gl_ssim_mean"] for r in sel], **kw)
        ax[2].plot(x, [100 * r["gl_mean_rel_diff"] for r in sel], **kw)
    spp = rows[0]["spp"]
    for a_, t in zip(ax, (f"GT variance: 1 - noise floor SSIM (mean, {spp} spp)",
                          "mismatch: 1 - SSIM(GL, GT mean)",
                          "mismatch: GL - GT droplet mean radiance, %")):
        a_.set_xscale("log")
        a_.set_xlabel("droplet roughness (GGX alpha)")
        a_.set_title(t, fontsize=9)
        a_.grid(alpha=0.3, which="both")
    ax[2].axhline(0, color="gray", lw=0.8)
    ax[0].legend(fontsize=8)
    fig.tight_layout()
    buf = _io.BytesIO()
    fig.savefig(buf, format="png", dpi=100)
    plt.close(fig)
    output.write_bytes(path, buf.getvalue())
