"""The HTML reports in a real browser (Debian's Chromium, driven by Selenium through
chromedriver; `./dropbench test` installs both): no console errors, every image decodes, a
click zooms every image of a row to the same whole-pixel scale, a drag pans them together, and
A/B swaps a backend's image for the ground truth; both forms (PNG files beside the page, moved
to another folder; `report --single-file`). Screenshots go under each run folder."""
from __future__ import annotations

import io
import json
import os
import shutil

import numpy as np
import pytest

from tests.conftest import SMALL_SUN_TABLE, run_cli

TINY = ["--particles", "300", "--resolution", "96x54", "--gt-spp", "8"]
CHROMIUM, DRIVER = "/usr/bin/chromium", "/usr/bin/chromedriver"


@pytest.fixture(scope="module")
def browser(tmp_path_factory):
    missing = [p for p in (CHROMIUM, DRIVER) if not os.path.exists(p)]
    if missing:      # `./dropbench test` installs them: in CI their absence is a failed set-up
        msg = f"{', '.join(missing)} not installed (scripts/setup.sh --test installs them)"
        pytest.fail(msg) if os.environ.get("CI") else pytest.skip(msg)
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service
    opts = webdriver.ChromeOptions()
    opts.binary_location = CHROMIUM
    # the background-networking flags: this machine's network is closed (see the env notes)
    for a in ("--headless=new", "--no-sandbox", "--disable-gpu", "--no-first-run",
              "--disable-background-networking", "--disable-component-update",
              "--disable-sync", "--disable-quic", "--window-size=1600,1000",
              f"--user-data-dir={tmp_path_factory.mktemp('chromium-profile')}"):
        opts.add_argument(a)
    opts.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    d = webdriver.Chrome(options=opts, service=Service(DRIVER))
    yield d
    d.quit()


def _open(d, report, images=5):
    d.get(report.as_uri())
    errors = [m for m in d.get_log("browser") if m["level"] == "SEVERE"]
    assert not errors, errors
    broken = d.execute_script(
        "return [...document.images].filter(i => !(i.complete && i.naturalWidth > 0))"
        ".map(i => i.alt)")
    assert not broken, broken
    assert d.execute_script("return document.images.length") >= images


def _row_state(d, row):
    return d.execute_script(
        "return [...arguments[0].querySelectorAll('.viewer')].map(v => ["
        "v.dataset.scale, v.querySelector('img').style.width,"
        "v.querySelector('img').style.transform])", row)


def _png(element) -> np.ndarray:
    from PIL import Image
    return np.asarray(Image.open(io.BytesIO(element.screenshot_as_png)).convert("RGB"), float)


def _exercise(d, report, shots):
    """Zoom, pan and A/B on the first backend row; screenshots into `shots`."""
    from selenium.webdriver.common.action_chains import ActionChains
    from selenium.webdriver.common.by import By
    shots.mkdir(exist_ok=True)
    _open(d, report)
    d.save_screenshot(str(shots / "report.png"))
    ab = d.find_element(By.CSS_SELECTOR, "details[open] button.ab")
    row = ab.find_element(By.XPATH, "ancestor::div[contains(@class, 'imgrow')]")
    viewers = row.find_elements(By.CSS_SELECTOR, ".viewer")
    assert len(viewers) >= 3                 # image, |difference|, SSIM map (FLIP when installed)
    d.execute_script("arguments[0].scrollIntoView()", row)
    before, pixels = _row_state(d, row), _png(viewers[0])
    assert {s[0] for s in before} == {"fit"}
    viewers[0].click()
    zoomed = _row_state(d, row)
    assert len({tuple(s) for s in zoomed}) == 1, zoomed     # every viewer: same scale and pan
    scale = zoomed[0][0]
    assert scale.endswith("x") and int(scale[:-1]) >= 1
    w = int(viewers[0].get_attribute("data-w"))
    assert zoomed[0][1] == f"{w * int(scale[:-1])}px"          # whole-pixel scale
    assert not np.array_equal(_png(viewers[0]), pixels)        # what is shown changed
    ActionChains(d).move_to_element(viewers[1]).click_and_hold().move_by_offset(-40, -20) \
        .release().perform()
    panned = _row_state(d, row)
    assert len({tuple(s) for s in panned}) == 1, panned       # the row moved together
    assert panned[0][:2] == zoomed[0][:2] and panned[0][2] != zoomed[0][2], panned  # a pan
    d.save_screenshot(str(shots / "zoomed.png"))
    img = viewers[0].find_element(By.TAG_NAME, "img")
    own = img.get_attribute("src")
    gt = d.find_element(By.ID, ab.get_attribute("data-gt")).get_attribute("src")
    assert own != gt
    ab.click()
    assert img.get_attribute("src") == gt and "ground truth" in ab.text
    d.save_screenshot(str(shots / "ab-ground-truth.png"))
    ab.click()
    assert img.get_attribute("src") == own
    errors = [m for m in d.get_log("browser") if m["level"] == "SEVERE"]
    assert not errors, errors


@pytest.mark.gl
@pytest.mark.mitsuba
def test_the_demo_report_works_in_a_browser(tmp_path, browser):
    # the demo's GT converges in shards: two of them are enough for its report, and its
    # ablation GTs need no more samples than the GT (the demo's 256 are for the real scene)
    p = run_cli("demo", *TINY, "--gt-max-spp", "16", "--ablation-spp", "16", *SMALL_SUN_TABLE,
                "--results", tmp_path, "--name", "demo")
    assert p.returncode == 0, p.stderr
    html = (tmp_path / "demo" / "report.html").read_text()
    assert "data:image" not in html and 'src="report-images/' in html
    moved = tmp_path / "elsewhere" / "demo"                # the folder moves as a whole
    shutil.move(tmp_path / "demo", moved)
    _exercise(browser, moved / "report.html", moved / "screenshots")
    _keep(moved / "screenshots", "demo")
    p = run_cli("report", moved, "--single-file")          # one file to mail
    assert p.returncode == 0, p.stderr
    assert not (moved / "report-images").exists()          # the files it no longer uses
    alone = tmp_path / "mailed.html"
    shutil.copy(moved / "report.html", alone)
    assert 'src="report-images/' not in alone.read_text()
    _exercise(browser, alone, tmp_path / "mailed-screenshots")


@pytest.mark.gl
@pytest.mark.mitsuba
def test_a_sweep_report_works_in_a_browser(tmp_path, browser):
    from selenium.webdriver.common.by import By
    p = run_cli("sweep", "tire-spray", *TINY, "--no-ablation", "--backend", "gl-tess",
                "--backend", "gl-impostor", "--grid", "particles=150,300",
                "--grid", "culling=none,cascade", "--images", "all", *SMALL_SUN_TABLE,
                "--results", tmp_path, "--name", "s")
    assert p.returncode == 0, p.stderr
    sw = tmp_path / "moved" / "s"                          # the folder moves as a whole
    shutil.move(tmp_path / "s", sw)
    report = sw / "report.html"
    for alt in ("speed vs error", "frame time vs droplets", "culling speed-up"):
        assert f'alt="{alt}"' in report.read_text(), alt
    _exercise(browser, report, sw / "screenshots")
    points = browser.find_elements(By.CSS_SELECTOR, "details.point")
    assert len(points) == len(json.loads((sw / "sweep.json").read_text())["points"])
    closed = next(x for x in points if not x.get_attribute("open"))
    closed.find_element(By.TAG_NAME, "summary").click()       # every point's images, not one
    assert closed.get_attribute("open") is not None
    assert closed.find_element(By.CSS_SELECTOR, ".viewer img").size["width"] > 0
    _keep(sw / "screenshots", "sweep")
    every = set(os.listdir(sw / "report-images"))
    p = run_cli("report", sw)                              # a sweep's default: the last point
    assert p.returncode == 0, p.stderr
    last = set(os.listdir(sw / "report-images"))
    assert last < every                                    # the others' files are gone
    _open(browser, report)
    points = browser.find_elements(By.CSS_SELECTOR, "details.point")
    assert [bool(x.find_elements(By.CSS_SELECTOR, ".viewer")) for x in points] == \
        [False] * (len(points) - 1) + [True]
    link = points[0].find_element(By.CSS_SELECTOR, "a")    # where the left-out frames are
    assert (sw / link.get_dom_attribute("href") / "gl-tess" / "image.png").is_file()


def _keep(shots, name):
    """DROPBENCH_SCREENSHOTS=DIR: also copy the screenshots there (for people to look at)."""
    dest = os.environ.get("DROPBENCH_SCREENSHOTS")
    if dest:
        shutil.copytree(shots, os.path.join(dest, name), dirs_exist_ok=True)
