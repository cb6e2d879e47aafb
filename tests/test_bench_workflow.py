"""The regression workflow: a planted regression is caught, two runs of the same code are
not flagged, and a baseline of another device is refused."""
import json

import pytest

from harness import bench
from scenes import InputError

pytestmark = pytest.mark.gl
SELECT = "(test_gl and tess and spray and 1e4 and cascade) or test_control"


def test_seeded_regression_caught_same_code_not(tmp_path):
    # threshold 20 %: two runs of the same code differ by a few percent here; switching the
    # cascade off costs about 2x on tire spray 10^4 with 4 layers (see the culling table)
    kw = dict(threshold=0.2, alpha=0.01, rounds=7, warmup=1, select=SELECT, root=tmp_path)
    s0, st0 = bench.bench(save_baseline=True, **kw)
    assert st0 == 0 and (tmp_path / s0["device_id"] / "baseline.json").exists()
    s1, st1 = bench.bench(do_compare=True, **kw)
    names = [r["name"] for r in s1["rows"]]
    assert len(names) == 1 and "cascade" in names[0]
    assert st1 == 0, s1["rows"]
    s2, st2 = bench.bench(do_compare=True, env_extra={"DROPBENCH_SEED_REGRESSION": "no-culling"},
                          **kw)
    assert st2 == 1 and s2["rows"][0]["verdict"] == "REGRESSION", s2["rows"]
    assert s2["rows"][0]["normalized"] > 1.2 and s2["rows"][0]["p"] < 0.01
    with open(s2["run"]) as f:
        run = json.load(f)
    extra = [b for b in run["benchmarks"] if "cascade" in b["name"]][0]["extra_info"]
    assert extra["device"] and extra["droplets"] == 10_000 and extra["primitives"] > 0


def test_refuses_another_devices_baseline(tmp_path):
    kw = dict(rounds=3, warmup=0, select="test_control", root=tmp_path)
    s0, _ = bench.bench(save_baseline=True, **kw)
    base = tmp_path / s0["device_id"] / "baseline.json"
    doc = json.loads(base.read_text())
    doc["dropbench_device"]["gl"] = "NVIDIA H100 | OpenGL 4.6"
    base.write_text(json.dumps(doc))
    with pytest.raises(InputError, match="another device"):
        bench.bench(do_compare=True, **kw)
