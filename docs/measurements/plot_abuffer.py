"""Speed against error at tire spray 10^4, 640x360, gl-impostor, with depth_order = abuffer
(abuffer-tire-spray-1e4-640x360.csv) beside the defaults and local_env = trace sweeps, all
against the same 1024-spp GT -> abuffer-tire-spray-1e4-640x360.png. The A-buffer's raster
points are left out: their images are the peel layers' (opaque droplets of raster coverage
need one layer), and their frame times the same within the noise of 5 frames.
Run from the repository: .venv/bin/python docs/measurements/plot_abuffer.py"""
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
from plot_local_trace import draw  # noqa: E402

draw([("gl-defaults-tire-spray-1e4-640x360", "tab:blue", "cubemap / probe"),
      ("local-trace-tire-spray-1e4-640x360", "tab:red", "local_env=trace"),
      ("abuffer-tire-spray-1e4-640x360", "tab:green", "depth_order=abuffer")],
     "abuffer-tire-spray-1e4-640x360",
     keep=lambda label: not ("abuffer" in label and "analytic" not in label))
