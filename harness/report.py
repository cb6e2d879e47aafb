"""Self-contained HTML report of a run (images embedded, opens offline)."""
from __future__ import annotations

import base64
import html
from datetime import datetime, timezone
from pathlib import Path

from scenes import Scene
from . import fingerprint, output


def _img(path: Path) -> str:
    data = base64.b64encode(Path(path).read_bytes()).decode()
    return f'<img alt="{html.escape(path.parent.name)}" src="data:image/png;base64,{data}">'


def _fmt(x, spec=".1f"):
    return "" if x is None else format(x, spec)


def write_run(run_dir: Path, scene: Scene, entries: list) -> Path:
    run_dir = Path(run_dir)
    summary = {"scene": {"id": scene.id, "name": scene.name, "droplets": scene.count,
                         "resolution": list(scene.camera.resolution), "source": scene.source},
               "entries": entries, "machine": fingerprint.machine(),
               "written": datetime.now(timezone.utc).isoformat(timespec="seconds")}
    output.write_json(run_dir / "summary.json", summary)
    rows, figs = [], []
    for e in entries:
        if e["status"] != "ok":
            rows.append(f"<tr><td>{html.escape(e['backend'])}</td><td colspan=7 class=bad>"
                        f"{html.escape(e['status'])}: {html.escape(e.get('reason', ''))}"
                        "</td></tr>")
            continue
        c = e["counts"]
        settings = ", ".join(f"{k}={v}" for k, v in sorted(e["settings"].items()))
        rows.append(
            f"<tr><td>{html.escape(e['backend'])}</td><td>{_fmt(e['frame_ms'])}</td>"
            f"<td>{_fmt(e['frame_ms_iqr'])}</td><td>{e['droplets_per_s']:.3g}</td>"
            f"<td>{c.get('primitives', '')}</td><td>{c.get('layers_used', '')}</td>"
            f"<td>{html.escape(e['device'])}</td><td class=small>{html.escape(settings)}</td>"
            "</tr>")
        png = run_dir / e["backend"] / "image.png"
        if png.exists():
            stages = ", ".join(f"{k} {v:.1f}" for k, v in e["stages_ms"].items())
            figs.append(f"<figure>{_img(png)}<figcaption><b>{html.escape(e['backend'])}</b>"
                        f" &mdash; stages (ms, median): {html.escape(stages)}</figcaption>"
                        "</figure>")
    m = summary["machine"]
    doc = f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>dropbench: {html.escape(scene.id)}</title>
<style>body{{font-family:sans-serif;margin:2em;max-width:1400px}}
table{{border-collapse:collapse}}td,th{{border:1px solid #ccc;padding:4px 8px;text-align:right}}
td:first-child{{text-align:left}}.small{{font-size:80%;text-align:left}}.bad{{color:#b00;text-align:left}}
figure{{display:inline-block;margin:0 1em 1em 0}}img{{max-width:640px;image-rendering:pixelated}}</style>
</head><body>
<h1>dropbench run: {html.escape(scene.name)}</h1>
<p>Scene <code>{html.escape(scene.id)}</code>: {scene.count} droplets,
{scene.camera.resolution[0]}&times;{scene.camera.resolution[1]} px,
{len(scene.occluders)} occluders, ior {scene.material.ior:g}.
Machine: {html.escape(m['cpu'])}, {m['cores']} cores, {m['memory_gib']} GiB.</p>
<h2>Throughput</h2>
<table><tr><th>backend</th><th>frame ms (median)</th><th>IQR</th><th>droplets/s</th>
<th>primitives</th><th>layers</th><th>device</th><th>settings</th></tr>
{''.join(rows)}</table>
<h2>Images</h2>
<p>Tone-mapped linear RGB (exposure 1, sRGB).</p>
{''.join(figs)}
</body></html>
"""
    path = run_dir / "report.html"
    output.write_text(path, doc)
    return path
