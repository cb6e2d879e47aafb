"""Scoring one point: every backend's image against the ground truth with the frame metrics
(SSIM, PSNR, FLIP) and the droplet metrics (harness.score.droplet_metrics), each droplet score
beside the null image's (the scene without droplets) and the reference's own floor
(harness.gt.floor), normalised between them; and the error split by ablation ground truths."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from scenes import io as scene_io
from harness.gt import converge
from harness.score import droplet_metrics as dm
from harness.gt import floor as floormod
from harness.score import metrics
from harness.jobs import output

HEADLINE = "ssim_cov"          # the normalised score of this is the headline figure
SPLIT_PARTS = ("tessellation", "coverage", "shading_lod", "local_scene", "droplet_droplet",
               "model_and_glints", "gt_noise")


def image(point_dir: Path, e: dict, name="image.npy"):
    p = Path(point_dir) / e["dir"] / name
    return np.load(p).astype(np.float64) if p.exists() else None


def reference_noise(point_dir, gt_entries, conv):
    """(shards, estimator, reference shard count, per-pixel variance of the reference): what
    the floor is estimated from. A converging GT: its shards; a fixed-spp one: its two seeds,
    of which seed 0 is the reference."""
    ok = [g for g in gt_entries if g["status"] == "ok"]
    if conv is not None and ok and ok[0].get("shard_dirs"):
        dirs = [Path(point_dir) / d for d in ok[0]["shard_dirs"]]
        var = image(point_dir, ok[0], "variance.npy")
        return converge.load(dirs), conv.get("estimator_used", conv["estimator"]), len(dirs), var
    if len(ok) >= 2:
        a, b = image(point_dir, ok[0]), image(point_dir, ok[1])
        return np.stack([a, b]), "mean", 1, 0.5 * (a - b) ** 2
    return None, "mean", 1, None


def score(img, ref, cov, mask, null, ids, radius, ref_var, floor=None, null_scores=None):
    """(every metric of img against ref, its maps {'ssim': .., 'flip': .. or None}); the
    droplet scores are normalised where null and floor scores are given."""
    full, region, smap = metrics.ssim(img, ref, mask)
    fmap = dm.flip_map(img, ref)
    out = {"ssim": full, "ssim_droplets": region, "psnr": metrics.psnr(img, ref),
           "flip": float(fmap.mean()) if fmap is not None else None}
    maps = {"ssim": smap, "flip": fmap}
    if cov is None:
        return out, maps
    out.update(dm.region_scores(img, ref, cov, smap=smap, fmap=fmap))
    if null is not None:
        out["per_droplet"] = dm.per_droplet(img, ref, null, ids, radius, ref_var)
    if floor is not None and null_scores is not None:
        out["normalised"] = {m: dm.normalise(out.get(m), null_scores.get(m), floor.get(m),
                                             m in dm.LOWER_IS_BETTER) for m in dm.SCORES}
        out["score"] = out["normalised"][HEADLINE]
    return out, maps


def reference(point_dir: Path, entries: dict, gt_entries: list, refs: dict, conv=None):
    """Everything an image is scored against, or None without a GT: the reference image, its
    coverage and droplet mask, the null image, droplet footprints, the reference's noise."""
    point_dir = Path(point_dir)
    ok_gt = [g for g in gt_entries if g["status"] == "ok"]
    if not ok_gt:
        return None
    ref = image(point_dir, ok_gt[0])
    cov = image(point_dir, ok_gt[0], "coverage.npy")
    if cov is None:        # no GT mask: fall back to the first GL coverage
        cov = next((c for e in entries.values() if e["status"] == "ok"
                    and (c := image(point_dir, e, "coverage.npy")) is not None), None)
    ok = {k: r for k, r in (refs or {}).items() if r.get("status") == "ok"}
    ids, radius = dm.footprints(scene_io.load(point_dir / scene_io.FROZEN))
    shards, kind, n_ref, ref_var = reference_noise(point_dir, gt_entries, conv)
    return {"ref": ref, "cov": cov, "mask": metrics.droplet_mask(cov) if cov is not None
            else None, "null": image(point_dir, ok["null"]) if "null" in ok else None,
            "ids": ids, "radius": radius, "ref_var": ref_var, "shards": shards, "kind": kind,
            "n_ref": n_ref, "gt_entries": ok_gt, "refs": ok}


def score_against(img, r: dict, floor=None, null_scores=None) -> tuple[dict, dict]:
    return score(img, r["ref"], r["cov"], r["mask"], r["null"], r["ids"], r["radius"],
                 r["ref_var"], floor, null_scores)


def evaluate(point_dir: Path, entries: dict, gt_entries: list, refs: dict, conv=None,
             halves=None) -> dict:
    """Metrics of every ok entry against the first GT entry. refs: the extra renders of
    the point ('null', 'envonly', 'isolated', 'hi' = gl-impostor at high supersampling);
    halves: a converged GT's half-vs-half noise floor (else seed 1 vs seed 0)."""
    point_dir = Path(point_dir)
    r = reference(point_dir, entries, gt_entries, refs, conv)
    if r is None:
        return {"noise_floor": None, "mask_pixels": None}
    if halves is None and len(r["gt_entries"]) > 1:
        halves = metrics.compare(image(point_dir, r["gt_entries"][1]), r["ref"], r["mask"])
    floor = (floormod.predicted_floor(r["shards"], r["cov"], r["kind"], r["n_ref"])
             if r["shards"] is not None and r["cov"] is not None else None)
    null_scores = score_against(r["null"], r)[0] if r["null"] is not None else None
    for e in entries.values():
        if e["status"] == "ok":
            e["metrics"], maps = score_against(image(point_dir, e), r, floor, null_scores)
            for kind, m in maps.items():          # the report shows both (harness.report)
                if m is not None:
                    output.write_npy(point_dir / e["dir"] / f"{kind}_map.npy",
                                     m.astype(np.float32))
    if r["mask"] is not None:
        output.write_npy(point_dir / "droplet_mask.npy", r["mask"])
    return {"noise_floor": halves, "floor": floor, "null": null_scores,
            "mask_pixels": int(r["mask"].sum()) if r["mask"] is not None else None,
            "error_split": error_split(point_dir, entries, r["refs"], r["ref"], r["cov"],
                                       floor)}


def score_image(point_dir: Path, point: dict, img) -> dict:
    """`dropbench score`: any renderer's image against a finished point's reference, with the
    point's own null scores and floor (so the figures compare with its backends')."""
    r = reference(point_dir, point["entries"], point.get("gt_entries", []),
                  point.get("references", {}), point.get("gt_convergence"))
    if r is None:
        from scenes import InputError
        raise InputError("RUN", f"{point_dir} has no ground truth to score against")
    if img.shape != r["ref"].shape:
        from scenes import InputError
        raise InputError("IMAGE", f"expected {r['ref'].shape[1]}x{r['ref'].shape[0]} RGB "
                         f"like the run's ground truth, got shape {img.shape}")
    return score_against(img, r, point.get("floor"), point.get("null"))[0]


def split_blockers(impostor_settings: dict) -> list[str]:
    """The gl-impostor settings that render what an ablation GT removes ('key=value'):
    with any of them the error split does not apply, and its references are not rendered."""
    return [f"{k}={impostor_settings[k]}" for k, off in (("local_env", "cubemap"),
                                                        ("interdroplet", "none"))
            if impostor_settings.get(k, off) != off]


def error_split(point_dir, entries, refs, ref, cov, floor) -> dict | None:
    """1 - coverage-weighted droplet SSIM of each GL entry, split by what each ablation
    removes (telescoping, so the parts sum to the total):
      tessellation      gl-impostor (exact geometry) against this entry
      coverage          gl-impostor at high supersampling against gl-impostor
      shading_lod       the same without the shading level of detail (shade_lod_px = 0:
                        every pixel shaded by the full model) against it
      local_scene       that image against the `envonly` GT (no occluders after the first
                        droplet hit) instead of the full one
      droplet_droplet   against the `isolated` GT (droplets see only the sky) instead
      gt_noise          1 - the full GT's predicted floor
      model_and_glints  what is left: the shading model, sun glints, the ablation GTs' noise.
    The telescoping holds only while GL leaves out what the ablation GTs remove; where
    gl-impostor renders the local scene or the light between droplets, the split is
    {"why_not": ...} (a traced local scene scored 0.095 closer to the full GT than to the
    `envonly` one at tire spray 10^3: a negative part)."""
    need = ("hi", "envonly", "isolated")
    imp = entries.get("gl-impostor")
    modelled = split_blockers(imp["settings"]) if imp and imp["status"] == "ok" else []
    if modelled:
        return {"why_not": f"gl-impostor renders what the ablation references remove "
                           f"({', '.join(modelled)}), so their differences are not its errors"}
    if cov is None or floor is None or floor.get(HEADLINE) is None or \
            not all(k in refs for k in need) or not imp or imp["status"] != "ok":
        return None
    s = lambda img, r: dm.region_scores(img, r, cov, with_flip=False)[HEADLINE]  # noqa: E731
    hi = image(point_dir, refs["hi"])
    # without the level of detail (a point rendered before that reference: the same image)
    full = image(point_dir, refs["hi_full"]) if "hi_full" in refs else hi
    s_imp = imp["metrics"][HEADLINE]
    s_hi, s_full = s(hi, ref), s(full, ref)
    s_env = s(full, image(point_dir, refs["envonly"]))
    s_iso = s(full, image(point_dir, refs["isolated"]))
    noise = 1.0 - floor[HEADLINE]
    used = (*need, *(("hi_full",) if "hi_full" in refs else ()))
    out = {"metric": f"1 - {HEADLINE}", "references": {k: refs[k]["dir"] for k in used},
           "scores": {"hi_vs_full": s_hi, "hi_lod0_vs_full": s_full,
                      "hi_lod0_vs_envonly": s_env, "hi_lod0_vs_isolated": s_iso},
           "entries": {}}
    for name, e in entries.items():
        if e["status"] != "ok" or not name.startswith("gl-"):
            continue
        s_x = e["metrics"][HEADLINE]
        parts = {"tessellation": s_imp - s_x, "coverage": s_hi - s_imp,
                 "shading_lod": s_full - s_hi, "local_scene": s_env - s_full,
                 "droplet_droplet": s_iso - s_env,
                 "model_and_glints": 1.0 - s_iso - noise, "gt_noise": noise}
        out["entries"][name] = {"total": 1.0 - s_x, **parts}
    return out
