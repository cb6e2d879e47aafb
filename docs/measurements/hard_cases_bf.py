"""The hard cases' brute-force cross-check of the reference (#32): for each case with resolved
droplets, the GT (sun = nee) against `sun = pathtraced` on the same scene, both on exact
spheres, compared by coverage-weighted droplet luminance with the brute force's 95 % interval
(gt_energy.py: a bootstrap over its shards). Usage (repository root):

    .venv/bin/python docs/measurements/hard_cases_bf.py OUT_DIR [RES] [NEE_SPP] [BF_SPP]

Writes OUT_DIR/hard-cases-bf.csv (one row a case) and prints each row."""
import csv
import json
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
CASES = ("close-corner", "crossing", "grazing-sun", "ior-low", "ior-high", "near-plane")


def gt(case, res, spp, out, name, *extra):
    t = time.perf_counter()
    # a fixed spp: the target is out of reach, so `gt` exits 1 (not converged) by design
    rc = subprocess.run([str(ROOT / "dropbench"), "gt", f"hard-cases:{case}", "--resolution",
                         res, "--shard-spp", "64", "--max-spp", str(spp), "--target", "0.9999",
                         "--gt-set", "geometry=exact", *extra, "--results", str(out), "--name",
                         name, "--quiet"], cwd=ROOT).returncode
    assert rc in (0, 1), f"dropbench gt {case} exited {rc}"
    return time.perf_counter() - t


def main():
    out = Path(sys.argv[1])
    res = sys.argv[2] if len(sys.argv) > 2 else "320x180"
    nee_spp = int(sys.argv[3]) if len(sys.argv) > 3 else 512
    bf_spp = int(sys.argv[4]) if len(sys.argv) > 4 else 4096
    rows = []
    for case in CASES:
        t_nee = gt(case, res, nee_spp, out, f"{case}-nee")
        t_bf = gt(case, res, bf_spp, out, f"{case}-bf", "--gt-set", "sun=pathtraced")
        p = subprocess.run([sys.executable, str(ROOT / "docs/measurements/gt_energy.py"),
                            str(out / f"{case}-nee"), str(out / f"{case}-bf")],
                           check=True, capture_output=True, text=True, cwd=ROOT)
        e = json.loads(p.stdout.strip().splitlines()[-1])
        row = {"case": case, "resolution": res, "nee_spp": nee_spp, "bf_spp": bf_spp,
               "nee_luminance": e["gt_luminance"], "bf_luminance": e["bf_luminance"],
               "bf_95_lo": e["bf_95"][0], "bf_95_hi": e["bf_95"][1], "ratio": e["ratio"],
               "inside": e["inside"], "nee_s": round(t_nee, 1), "bf_s": round(t_bf, 1)}
        print(json.dumps(row), flush=True)
        rows.append(row)
        with open(out / "hard-cases-bf.csv", "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=list(rows[0]))
            w.writeheader()
            w.writerows(rows)


if __name__ == "__main__":
    main()
