"""The front door stays a front door: README.md fits on a few screens, every relative link in
it and in docs/ leads to a file, and docs/measurements/README.md names every measurement file."""
from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
MEASUREMENTS = ROOT / "docs" / "measurements"
LINK = re.compile(r"\]\(([^)#\s]+)(?:#[^)]*)?\)")


def test_the_readme_is_at_most_250_lines():
    n = len((ROOT / "README.md").read_text().splitlines())
    assert n <= 250, f"README.md has {n} lines; move the detail to docs/"


def test_every_relative_link_leads_to_a_file():
    pages = [ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md"))]
    broken = [f"{page.relative_to(ROOT)}: {target}" for page in pages
              for target in LINK.findall(page.read_text())
              if "://" not in target and not (page.parent / target).exists()]
    assert not broken, broken


def test_the_measurement_index_names_every_measurement_file():
    index = (MEASUREMENTS / "README.md").read_text()
    names = set(re.findall(r"[\w.+-]+\.\w+", index))

    def named(f: Path) -> bool:   # "x.csv/.png" names x.csv and x.png
        stem, ext = f.name.rsplit(".", 1)
        return f.name in names or re.search(re.escape(stem) + r"\.\w+/\." + ext, index)
    missing = [f.name for f in sorted(MEASUREMENTS.iterdir())
               if f.is_file() and f.name != "README.md" and not named(f)]
    assert not missing, f"docs/measurements/README.md does not name {missing}"
