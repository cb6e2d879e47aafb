"""Benchmark history: every bench run's medians under results/bench/<device>/history/, one
file per run named by time and commit, and a chart of each benchmark over those runs with the
steps marked (a change beyond the threshold between consecutive runs that the next run keeps)."""
from __future__ import annotations

import json
from pathlib import Path

from . import fingerprint, output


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
    """Indices i where values[i] / values[i-1] leaves [1/(1+t), 1+t] and values[i+1] (if
    any) stays on the new side: a lasting step, not one noisy run."""
    out = []
    for i in range(1, len(values)):
        r = values[i] / values[i - 1]
        if 1 / (1 + threshold) <= r <= 1 + threshold:
            continue
        if i + 1 < len(values):
            r2 = values[i + 1] / values[i - 1]
            if (r > 1) != (r2 > 1) or 1 / (1 + threshold) <= r2 <= 1 + threshold:
                continue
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
