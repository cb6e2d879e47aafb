"""Frame time against droplets, log-log, per configuration, with the fitted slope, from a
speed_runs.py JSON (the report's own chart, harness.report.charts.scaling). Usage (repository root):
  .venv/bin/python docs/measurements/plot_speed_scaling.py IN.json OUT.png"""
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))
from harness.report.charts import scaling  # noqa: E402

runs = json.load(open(sys.argv[1]))
rows = [{"status": "ok", "backend": r["backend"] + "".join(f" {k}={v}" for k, v in r["settings"].items()),
         "settings": {}, "droplets": r["n"], "frame_ms": r["median_ms"]} for r in runs]
png, fits = scaling(rows)
Path(sys.argv[2]).write_bytes(png)
for name, slope in fits.items():
    print(f"{name}: slope {slope:.2f}")
