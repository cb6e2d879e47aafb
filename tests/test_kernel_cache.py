"""Dr.Jit keeps compiled kernels on disk (~/.drjit), keyed by their code, and a GT process
compiles its frame's kernel in 1-3 s. An array's alignment is part of that code, so the
arrays handed to Dr.Jit start at a fixed alignment (backends/mitsuba/arrays.py): the same
render in the next process then compiles nothing."""
import os
from pathlib import Path

import numpy as np
import pytest

from backends.mitsuba import arrays
from harness.jobs import isolate
from tests.conftest import frozen


@pytest.mark.parametrize("offset", [0, 1, 3, 7])
def test_aligned_copies_start_at_the_alignment(offset):
    base = np.arange(1000, dtype=np.float32)[offset:]
    a = arrays.aligned(base, np.float32)
    assert a.ctypes.data % arrays.ALIGN == 0 and np.array_equal(a, base)
    cols = np.arange(30.0).reshape(10, 3)
    assert all(arrays.aligned(cols[:, j]).ctypes.data % arrays.ALIGN == 0 for j in range(3))


@pytest.mark.mitsuba
def test_a_second_process_finds_the_gt_frames_kernel_in_the_cache(tmp_path, monkeypatch):
    tables = os.environ.get("DROPBENCH_TABLE_CACHE",
                            str(Path.home() / ".cache" / "dropbench" / "sun-tables"))
    monkeypatch.setenv("DROPBENCH_TABLE_CACHE", tables)         # the orders tables stay shared
    monkeypatch.setenv("HOME", str(tmp_path / "home"))          # an empty kernel cache
    ref = frozen(tmp_path / "scene", "tire-spray", 300, 0, (320, 180))
    runs = []
    for i in range(2):
        r = isolate.run_isolated({**ref, "backend": "mitsuba", "use_cache": False,
                                  "settings": {"spp": 4, "coverage_spp": 16,
                                               "sun_rays": 1 << 16},
                                  "out": str(tmp_path / f"r{i}")})
        assert r["status"] == "ok", r
        runs.append(r)
    assert runs[0]["counts"]["samples"] < 4 * 320 * 180      # the focused sampling's kernel
    assert runs[0]["stages_ms"]["compile"] > 0
    assert runs[1]["stages_ms"]["compile"] == 0, runs[1]["stages_ms"]
    a, b = (np.load(tmp_path / f"r{i}" / "image.npy") for i in range(2))
    assert np.array_equal(a, b)
