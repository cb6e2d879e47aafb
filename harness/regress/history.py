"""Benchmark history: every bench run's medians under results/bench/<device>/history/, one
file per run named by time and commit, and a chart of each benchmark over those runs with the
steps marked (a change of level beyond the threshold, see `steps`)."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from harness.jobs import fingerprint
from harness.jobs import output


def record(dev_dir: Path, run: dict, stamp: str) -> Path:
    src = fingerprint.source()
    commit = (src or {}).get("commit") or "unknown"
    f = Path(dev_dir) / "history" / f"{stamp}-{commit[:12]}.json"
    output.write_json(f, {"stamp": stamp, "source": src,
                          "median_ms": {n: r["median"] * 1e3 for n, r in run.items()}})
    return f


def load(dev_dir: Path) -> list[dict]:
    return [json.loads(f.read_text())
            for f in sorted((Path(dev_dir) / "history").glob("*.json"))]


def steps(values, threshold: float) -> list[int]:
    """Indices where the run's level changes beyond the threshold: the median of the (up to)
    three runs from i against that of the three before, run i itself on the new side; one
    outlier moves neither median. A step is marked once, at its first run; the newest run alone can only be told from noise
    by the next one, so a change there is marked too."""
    band = (1 / (1 + threshold), 1 + threshold)
    out = []
    for i in range(1, len(values)):
        before = float(np.median(values[max(0, i - 3):i]))
        after = float(np.median(values[i:i + 3]))
        first = values[i] / before               # the step's own run is on the new side
        if not band[0] <= after / before <= band[1] and not band[0] <= first <= band[1] \
                and (after > before) == (first > 1) and (not out or out[-1] != i - 1):
            out.append(i)
    return out


def draw(dev_dir: Path, threshold: float = 0.2) -> tuple[Path, dict]:
    """history.png beside the history folder; returns (path, {benchmark: [step commits]})."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    runs = load(dev_dir)
    if not runs:
        from scenes import InputError
        raise InputError("--history", f"no bench runs recorded under {dev_dir}/history yet")
    names = sorted({n for r in runs for n in r["median_ms"]})
    labels = [f"{(r.get('source') or {}).get('commit', '?')[:7]}\n{r['stamp'][4:13]}"
              for r in runs]
    fig, ax = plt.subplots(figsize=(max(6, 0.7 * len(runs) + 4), 5), dpi=100)
    found = {}
    for n in names:
        xs = [i for i, r in enumerate(runs) if n in r["median_ms"]]
        ys = [runs[i]["median_ms"][n] for i in xs]
        line = ax.plot(xs, ys, "o-", ms=3, label=n[:60])[0]
        st = steps(ys, threshold)
        if st:
            found[n] = [labels[xs[i]].split("\n")[0] for i in st]
            ax.scatter([xs[i] for i in st], [ys[i] for i in st], s=120, facecolors="none",
                       edgecolors=line.get_color(), linewidths=2)
    ax.set_yscale("log")
    ax.set_xticks(range(len(runs)), labels, fontsize=7)
    ax.set_ylabel("median ms (log)")
    ax.set_title(f"benchmarks over runs; circled: a lasting step beyond {threshold:.0%}")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=6, loc="center left", bbox_to_anchor=(1.01, 0.5))
    path = Path(dev_dir) / "history.png"
    import io
    buf = io.BytesIO()
    fig.savefig(buf, format="png", bbox_inches="tight")
    plt.close(fig)
    output.write_bytes(path, buf.getvalue())
    return path, found
