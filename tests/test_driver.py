"""The driver: run / sweep / compare / report, isolation, atomic writes, resumable sweeps."""
import base64
import json
import os
import signal
import subprocess
import sys
import time
from html.parser import HTMLParser
from pathlib import Path

import numpy as np
import pytest

from harness.jobs import output
from tests.conftest import SMALL_SUN_TABLE, run_cli

TINY = ["--particles", "300", "--resolution", "96x54"]

RUN_JSON_KEYS = {"status": str, "backend": str, "settings": dict, "scene": dict,
                 "frame_ms": float, "frame_ms_iqr": float, "frames_ms": list,
                 "droplets_per_s": float, "stages_ms": dict, "prepare_ms": float,
                 "counts": dict, "device": str, "machine": dict, "finite": bool,
                 "peak_rss_mib": float, "finished": str}


class _Html(HTMLParser):
    VOID = {"meta", "img", "br", "hr", "link", "input"}

    def __init__(self):
        super().__init__()
        self.stack, self.imgs, self.errors = [], [], []

    def handle_starttag(self, tag, attrs):
        if tag == "img":
            self.imgs.append(dict(attrs))
        if tag not in self.VOID:
            self.stack.append(tag)

    def handle_endtag(self, tag):
        if tag in self.VOID:
            return
        if not self.stack or self.stack[-1] != tag:
            self.errors.append(f"unbalanced </{tag}> (open: {self.stack[-3:]})")
        else:
            self.stack.pop()


def check_report(path: Path, base: Path, expect_images=True):
    """The HTML is well formed and every image it references exists (and decodes)."""
    text = path.read_text()
    assert text.startswith("<!DOCTYPE html>")
    p = _Html()
    p.feed(text)
    assert not p.errors and not p.stack, (p.errors, p.stack)
    assert bool(p.imgs) == expect_images
    for img in p.imgs:
        src = img["src"]
        if src.startswith("data:image/png;base64,"):
            assert base64.b64decode(src.split(",", 1)[1])[:8] == b"\x89PNG\r\n\x1a\n"
        else:
            assert (base / src).exists(), src
    return text


@pytest.mark.gl
@pytest.mark.mitsuba
def test_run_writes_results_and_a_readable_report(tmp_path):
    p = run_cli("run", "hard-cases:grazing-sun", *TINY, "--gt-spp", "8", "--no-ablation",
                *SMALL_SUN_TABLE, "--results", tmp_path, "--name", "r1", "--set", "lod_px=1")
    assert p.returncode == 0, p.stderr
    d = tmp_path / "r1"
    summary = json.loads((d / "summary.json").read_text())
    point = summary["point"]
    e = point["entries"]["gl-tess"]
    assert e["status"] == "ok" and e["settings"]["lod_px"] == 1.0
    for k, t in RUN_JSON_KEYS.items():
        assert isinstance(e[k], t), (k, type(e[k]))
    assert set(e["scene"]) >= {"id", "droplets", "resolution"} and e["frame_ms"] > 0
    assert {"cpu", "cores", "packages"} <= set(e["machine"])
    assert {"scipy", "pillow", "flip-evaluator"} <= set(e["machine"]["packages"])
    head = subprocess.run(["git", "-C", str(Path(__file__).resolve().parent.parent), "rev-parse",
                           "HEAD"], capture_output=True, text=True).stdout.strip()
    assert e["source"]["commit"] == head == summary["source"]["commit"]
    assert isinstance(e["source"]["dirty"], bool)
    assert e["metrics"]["ssim"] is not None and point["noise_floor"]["ssim"] is not None
    assert len(point["gt_entries"]) == 2 and all(g["status"] == "ok" for g in point["gt_entries"])
    run_json = json.loads((d / "gl-tess" / "run.json").read_text())
    assert run_json["frame_ms"] == e["frame_ms"]
    import pandas as pd
    df = pd.read_csv(d / "results.csv")
    assert list(df["backend"]) == list(point["entries"])
    row = df[df["backend"] == "gl-tess"].iloc[0]
    assert row["metric.ssim"] == pytest.approx(e["metrics"]["ssim"])
    assert row["set.lod_px"] == 1.0 and row["gt.spp"] == 8
    text = check_report(d / "report.html", d)
    assert "gl-tess" in text and "ground truth" in text and 'alt="speed vs error"' in text
    # report rebuilds from the folder alone
    os.remove(d / "report.html")
    os.remove(d / "results.csv")
    assert run_cli("report", d).returncode == 0 and (d / "report.html").exists()
    assert (d / "results.csv").exists()


@pytest.mark.gl
def test_sweep_survives_a_crashing_backend(tmp_path):
    env = dict(os.environ, DROPBENCH_FAULT="gl-tess:abort")
    p = subprocess.run([sys.executable, "-m", "harness.cli", "--quiet", "sweep", "tire-spray",
                        *TINY, "--no-gt", "--grid", "culling=none,cascade", "--backend", "gl-tess",
                        "--backend", "gl-impostor", "--results", str(tmp_path), "--name", "s"],
                       capture_output=True, text=True, env=env)
    assert p.returncode == 0, p.stderr
    sw = json.loads((tmp_path / "s" / "sweep.json").read_text())
    assert len(sw["points"]) == 2
    for pt in sw["points"]:
        e = pt["entries"]["gl-tess"]
        assert e["status"] == "failed" and "SIGABRT" in e["reason"]
        assert pt["entries"]["gl-impostor"]["status"] == "ok"      # the sweep went on
    text = check_report(tmp_path / "s" / "report.html", tmp_path / "s")
    assert "SIGABRT" in text


@pytest.mark.gl
def test_sweep_grid_runs_and_resumes_after_interrupt(tmp_path):
    args = [sys.executable, "-m", "harness.cli", "--quiet", "sweep", "tire-spray",
            "--resolution", "96x54", "--no-gt", "--backend", "gl-tess", "--grid", "particles=200,400",
            "--grid", "lod_px=0.5,1,2", "--grid", "culling=none", "--results", str(tmp_path),
            "--name", "s"]
    proc = subprocess.Popen(args, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    points = tmp_path / "s" / "points"
    t0 = time.time()
    while time.time() - t0 < 120 and len(list(points.glob("*/point.json"))) < 2:
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    done = {f.parent.name: f.stat().st_mtime_ns for f in points.glob("*/point.json")}
    assert 2 <= len(done) < 6, done
    p = subprocess.run(args, capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    after = {f.parent.name: f.stat().st_mtime_ns for f in points.glob("*/point.json")}
    assert len(after) == 6
    assert all(after[k] == v for k, v in done.items())          # finished points not redone
    sw = json.loads((tmp_path / "s" / "sweep.json").read_text())
    prims = {(p["values"]["particles"], p["values"]["lod_px"]):
             p["entries"]["gl-tess"]["counts"]["primitives_layer0"] for p in sw["points"]}
    assert prims[(200, 0.5)] >= prims[(200, 1)] >= prims[(200, 2)]
    assert prims[(400, 0.5)] > prims[(200, 0.5)]
    assert not list(tmp_path.rglob(".*.tmp*"))
    import pandas as pd
    df = pd.read_csv(tmp_path / "s" / "results.csv")               # the tidy table
    assert len(df) == 6 and set(df["backend"]) == {"gl-tess"}
    assert sorted(zip(df["grid.particles"], df["grid.lod_px"])) == sorted(prims)
    got = {(r["grid.particles"], r["grid.lod_px"]): r["count.primitives"] for _, r in df.iterrows()}
    assert all(got[k] >= prims[k] for k in prims) and (df["frame_ms"] > 0).all()


def test_atomic_writes_keep_the_old_file(tmp_path):
    f = tmp_path / "run.json"
    output.write_json(f, {"a": 1})
    with pytest.raises(TypeError):
        output.write_json(f, {"a": object()})
    assert json.loads(f.read_text()) == {"a": 1}
    assert [p.name for p in tmp_path.iterdir()] == ["run.json"]
    output.write_npy(tmp_path / "x.npy", np.arange(3))
    assert np.array_equal(np.load(tmp_path / "x.npy"), np.arange(3))


MADE_ONCE = r"""
import sys, time
from pathlib import Path
from scenes import atomic
f, log = Path(sys.argv[1]), Path(sys.argv[2])
def make():
    with open(log, "a") as fh:
        fh.write("made\n")
    time.sleep(0.5)                  # long enough that the other processes are waiting
    return "table"
print(atomic.made_once(f, Path.read_text, make, lambda p, v: atomic.write(p, lambda h: h.write(v),
                                                                          "w")))
"""


def test_a_table_wanted_by_processes_started_together_is_made_once(tmp_path):
    """The sun tables' cache: a GT's shard workers start together and all miss it."""
    f, log = tmp_path / "cache" / "t.npz", tmp_path / "log"
    procs = [subprocess.Popen([sys.executable, "-c", MADE_ONCE, str(f), str(log)],
                              stdout=subprocess.PIPE, text=True) for _ in range(4)]
    outs = [p.communicate(timeout=60)[0].strip() for p in procs]
    assert outs == ["table"] * 4 and log.read_text() == "made\n"
    assert f.read_text() == "table"
    # a folder it cannot make (its parent is a file; root writes anywhere else): made
    # here, still returned
    from scenes import atomic
    assert atomic.made_once(f / "x" / "t", Path.read_text, lambda: "v",
                            lambda p, v: p.write_text(v)) == "v"

@pytest.mark.gl
def test_compare_images_and_runs(tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    for d, lod in ((a, "0.25"), (b, "8")):
        p = run_cli("render", "hard-cases:grazing-sun", *TINY, "--backend", "gl-tess",
                    "--set", f"lod_px={lod}", "--out", d)
        assert p.returncode == 0, p.stderr
    p = run_cli("--json", "compare", a, b)
    assert p.returncode == 0, p.stderr
    res = json.loads(p.stdout)["pairs"]["gl-tess"]
    assert 0 < res["metrics"]["ssim"] < 1 and "frame_ms" in res["ratios"]
    p = run_cli("--json", "compare", a / "image.npy", a / "image.npy")
    assert json.loads(p.stdout)["metrics"]["ssim"] == pytest.approx(1.0)
    p = run_cli("compare", a, tmp_path / "nope")
    assert p.returncode == 2 and p.stderr.startswith("error: compare:")


@pytest.mark.gl
def test_bad_settings_fail_before_rendering(tmp_path):
    p = run_cli("sweep", "cloud", *TINY, "--no-gt", "--grid", "lod_px=0.5,banana",
                "--results", tmp_path)
    assert p.returncode == 2 and "lod_px" in p.stderr and "Traceback" not in p.stderr
    p = run_cli("run", "cloud", *TINY, "--no-gt", "--set", "nosuch=1", "--results", tmp_path)
    assert p.returncode == 2 and "nosuch" in p.stderr
    assert not list(tmp_path.rglob("*.npy"))


@pytest.mark.slow
def test_sweep_points_on_a_local_cluster_match_a_serial_sweep(tmp_path):
    args = ["--quiet", "sweep", "tire-spray", *TINY, "--no-gt", "--backend", "gl-tess",
            "--grid", "lod_px=0.5,2", "--results", tmp_path]
    assert run_cli(*args, "--name", "serial").returncode == 0
    p = run_cli(*args, "--name", "dask", "--workers", "2")
    assert p.returncode == 0, p.stderr
    for pid in ("lod_px=0.5", "lod_px=2"):
        a = np.load(tmp_path / "serial" / "points" / pid / "gl-tess" / "image.npy")
        b = np.load(tmp_path / "dask" / "points" / pid / "gl-tess" / "image.npy")
        assert np.array_equal(a, b), pid
    sw = json.loads((tmp_path / "dask" / "sweep.json").read_text())
    assert [p["values"]["lod_px"] for p in sw["points"]] == [0.5, 2.0]


def test_settings_lists_every_option_and_the_readme_agrees():
    """`dropbench settings` prints each backend's options from their declarations, and the
    table of shared GL settings in docs/settings.md gives the same defaults."""
    import re
    from backends.gl_tess import GLTessBackend
    p = run_cli("--json", "settings")
    assert p.returncode == 0, p.stderr
    got = json.loads(p.stdout)
    assert got["mitsuba"]["role"] == "reference" and got["gl-tess"]["role"] == "candidate"
    opts = GLTessBackend.all_options()
    assert set(got["gl-tess"]["options"]) == set(opts)
    doc = (Path(__file__).resolve().parent.parent / "docs" / "settings.md").read_text()
    table = doc.split("**Backend settings**", 1)[1].split("\n\n", 2)[1]   # the first table
    rows = re.findall(r"^\| `(\w+)` \| `?([^`|]+?)`? \|", table, re.M)
    assert len(rows) >= 10
    for name, default in rows:
        assert name in opts, f"docs/settings.md lists {name}, which no GL option declares"
        want = opts[name].default
        assert (float(default) == want) if isinstance(want, (int, float)) else default == want, \
            (name, default, want)
    p = run_cli("settings", "nosuch")
    assert p.returncode == 2 and p.stderr.count("\n") == 1


def test_global_flags_work_after_the_subcommand(tmp_path):
    new = ["scene", "new", "cloud", "--particles", "10", "--out"]
    for args in (["--json", *new, tmp_path / "a.toml"], [*new, tmp_path / "b.toml", "--json"]):
        p = run_cli(*args)
        assert p.returncode == 0, p.stderr
        assert json.loads(p.stdout)["toml"].endswith(".toml")
    p = run_cli(*new, tmp_path / "c.toml", "--quiet")
    assert p.returncode == 0 and p.stdout == ""


def _strict_json(text):
    """json.loads that refuses NaN / Infinity (which Python's json accepts by default)."""
    def refuse(c):
        raise ValueError(f"not JSON: {c}")
    return json.loads(text, parse_constant=refuse)


@pytest.mark.gl
def test_a_sweep_renders_each_distinct_configuration_once_and_compares_with_another(tmp_path):
    """gl-impostor has no lod_px: a lod_px grid renders it once and the other points share
    that render (same files, scored against their own ground truth); a rerun says what it
    skipped; two sweeps compare point by point, in strict JSON."""
    args = ["sweep", "cloud", *TINY, "--no-gt", "--backend", "gl-tess", "--backend",
            "gl-impostor", "--grid", "lod_px=0.5,2", "--results", tmp_path]
    p = run_cli(*args, "--name", "a")
    assert p.returncode == 0, p.stderr
    assert "2 points" in p.stderr and "1 renders shared" in p.stderr, p.stderr
    sw = json.loads((tmp_path / "a" / "sweep.json").read_text())
    first, second = (pt["entries"] for pt in sw["points"])
    assert "shared_from" not in first["gl-impostor"]
    assert second["gl-impostor"]["shared_from"] == "lod_px=0.5"
    assert "shared_from" not in second["gl-tess"]                  # lod_px reaches gl-tess
    pa, pb = (tmp_path / "a" / "points" / n for n in ("lod_px=0.5", "lod_px=2"))
    assert os.path.samefile(pa / "gl-impostor" / "image.npy", pb / "gl-impostor" / "image.npy")
    assert first["gl-impostor"]["frame_ms"] == second["gl-impostor"]["frame_ms"]
    assert json.loads((pb / "point.json").read_text())["entries"]["gl-impostor"]["status"] == "ok"
    p = run_cli(*args, "--name", "a")
    assert p.returncode == 0 and "2 already done (resumed: skipped)" in p.stderr, p.stderr
    html = (tmp_path / "a" / "report.html").read_text()
    assert "shared: the render of lod_px=0.5" in html

    assert run_cli(*args, "--name", "b").returncode == 0
    p = run_cli("--json", "compare", tmp_path / "a", tmp_path / "b")
    assert p.returncode == 0, p.stderr
    res = _strict_json(p.stdout)
    assert set(res["points"]) == {"lod_px=0.5", "lod_px=2"}
    for pts in res["points"].values():
        assert set(pts) == {"gl-tess", "gl-impostor"}
        for pair in pts.values():     # same code, same scene: the images agree
            m = pair["metrics"]
            assert m["ssim"] > 0.999 and (m["psnr"] is None or m["psnr"] > 40), m
    assert res["backends"]["gl-tess"]["points"] == 2
    assert res["backends"]["gl-tess"]["frame_ms_geomean_ratio"] > 0
    p = run_cli("compare", tmp_path / "a", pa)
    assert p.returncode == 2 and "sweep with a sweep" in p.stderr
    p = run_cli("compare", pa, pb)                                 # two sweep points
    assert p.returncode == 0 and "gl-tess" in p.stdout, p.stderr


def test_every_command_help_shows_defaults_and_an_example():
    from harness.cli import EXAMPLES
    for cmd in EXAMPLES:
        p = run_cli(*cmd.split(), "--help")
        assert p.returncode == 0, (cmd, p.stderr)
        assert f"example:\n  dropbench {cmd}" in p.stdout, cmd
    text = run_cli("run", "--help").stdout
    for opt in ("--gt-spp GT_SPP", "--timeout TIMEOUT", "--gt-max-spp GT_MAX_SPP"):
        line = text[text.index(opt):].split("  --", 1)[0]
        assert "(default: " in " ".join(line.split()), opt


def test_result_files_are_strict_json(tmp_path):
    output.write_json(tmp_path / "x.json", {"psnr": float("inf"), "v": [float("nan"), 1.0],
                                            "a": np.float32(2.5)})
    assert _strict_json((tmp_path / "x.json").read_text()) == {"psnr": None, "v": [None, 1.0],
                                                                "a": 2.5}
