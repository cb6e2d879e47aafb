"""Golden images: the frames a fixed set of (backend, scene, settings) cases rendered on one
device, so a refactor can show it changed no pixel. `python -m tests.golden` rewrites them
(only after a change that is meant to alter images; say so in the commit)."""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

DIR = Path(__file__).parent / "data" / "golden"

# name -> (backend, scene, particles, resolution, settings): every GL stage and option that
# changes the pipeline's path (culling modes, peeling, supersampling, LOD variants), and the GT
CASES = {
    "tess-tire": ("gl-tess", "tire-spray", 20000, (96, 54), {}),
    "impostor-tire-paper": ("gl-impostor", "tire-spray", 20000, (96, 54), {"shade_lod_px": 0,
                                                                         "sun_model": "paper"}),
    "tess-cascade-transmit": ("gl-tess", "tire-spray", 20000, (96, 54),
                              {"culling": "cascade", "composite": "transmit",
                               "peel_layers": 4}),
    "tess-hiz-ss2": ("gl-tess", "tire-spray", 20000, (96, 54),
                     {"culling": "occlusion-hiz", "supersample": 2, "small_px": 0.3}),
    "tess-paper-split": ("gl-tess", "cloud", 3000, (64, 36),
                         {"orientation": "paper", "shading_point": "facet",
                          "draw_vertices": 200, "culling": "occlusion",
                          "sun_model": "paper"}),
    "tess-close": ("gl-tess", "hard-cases:close-corner", None, (48, 27), {"fixed_level": 5}),
    "impostor-grazing": ("gl-impostor", "hard-cases:grazing-sun", None, (48, 27),
                         {"refracted_paths": "first", "sun_model": "paper"}),
    "impostor-rain-transmit": ("gl-impostor", "rain", 3000, (64, 36),
                               {"composite": "transmit", "culling": "cascade"}),
    "mitsuba-tire": ("mitsuba", "tire-spray", 20000, (48, 27), {"spp": 16}),
}


def render(name: str):
    """(image, coverage or None, device) of one case, rendered in this process."""
    from backends.base import load_backend
    from scenes import io
    backend_name, arg, n, res, given = CASES[name]
    scene = io.scene_from_arg(arg, n, None, res)
    backend = load_backend(backend_name)()
    settings = backend.settings({"warmup": 0, "frames": 1, **given})
    backend.prepare(scene, settings)
    try:
        f = backend.render()
        cov = f.coverage if f.coverage is not None else backend.extra_coverage()
    finally:
        backend.close()
    return f.image, cov, f.device


def write(names):
    DIR.mkdir(parents=True, exist_ok=True)
    for name in names:
        img, cov, dev = render(name)
        np.savez_compressed(DIR / f"{name}.npz", image=img,
                            coverage=np.zeros(0) if cov is None else cov, device=dev)
        print(name, dev)


if __name__ == "__main__":
    write(sys.argv[1:] or CASES)
