"""A headless-browser screenshot of each report, checked for being non-blank, and the page laid
out at 1400 px: no horizontal scrollbar, every plot decoded.

Needs Debian's chromium (scripts/setup.d/40-chromium.sh installs it); skipped, with the
reason, only when no chromium is on PATH.
"""

from __future__ import annotations

import json
import re
import shutil
import subprocess

import numpy as np
import pytest

import reports_fixture as fx
from deckmark.reports.layout import build_layout_report
from deckmark.reports.detectors import build_detectors_report
from deckmark.reports.lens import build_lens_report
from deckmark.reports.load import load_results
from deckmark.reports.sweep import build_sweep_report
from deckmark.reports.thesis import build_thesis_report

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
pytestmark = pytest.mark.skipif(CHROMIUM is None, reason="chromium not installed (scripts/setup.d/40-chromium.sh "
                                                          "installs it as root: apt-get install chromium)")

BUILDERS = {"layout": build_layout_report, "sweep": build_sweep_report, "lens": build_lens_report,
            "thesis": build_thesis_report, "detectors": build_detectors_report}


BROWSER = [CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
           "--disable-background-networking", "--disable-component-update", "--disable-sync"]
WIDTH_PX = 1400

# Run in the page once it has loaded: the document's widths and how many images decoded
PROBE = ("<script>window.addEventListener('load',function(){var im=[].slice.call(document.images);"
         "var p=document.createElement('pre');p.id='probe';p.textContent=JSON.stringify({"
         "scroll:document.documentElement.scrollWidth,client:document.documentElement.clientWidth,"
         "images:im.length,decoded:im.filter(function(i){return i.complete&&i.naturalWidth>0}).length,"
         "inner:[].slice.call(document.querySelectorAll('div,table,figure,details')).filter(function(e){"
         "return e.scrollWidth>e.clientWidth+1}).map(function(e){return e.id||e.className||e.tagName})});"
         "document.body.appendChild(p);});</script>")


def screenshot(page, png, profile):
    cmd = [*BROWSER, f"--user-data-dir={profile}", f"--screenshot={png}", f"--window-size={WIDTH_PX},1600",
           page.as_uri()]
    subprocess.run(cmd, check=True, capture_output=True, timeout=120)


def layout_probe(page, profile) -> dict:
    """The page as chromium lays it out at WIDTH_PX: scrollWidth, clientWidth, images and decoded images,
    and the boxes whose content is wider than they are (``inner``: what would scroll sideways)."""
    probed = page.with_name(page.stem + ".probe.html")
    probed.write_text(page.read_text().replace("</body>", PROBE + "</body>"))
    cmd = [*BROWSER, f"--user-data-dir={profile}", f"--window-size={WIDTH_PX},1000", "--virtual-time-budget=5000",
           "--dump-dom", probed.as_uri()]
    dom = subprocess.run(cmd, check=True, capture_output=True, text=True, timeout=120).stdout
    found = re.search(r"<pre id=\"probe\">(.*?)</pre>", dom)
    assert found, "the probe did not run in the page"
    return json.loads(found.group(1))


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    configs = fx.sweep_configs()[:4]
    return fx.write_folder(tmp_path_factory.mktemp("run"), fx.make_tables(configs=configs))


@pytest.mark.parametrize("kind", list(BUILDERS))
def test_screenshot_is_not_blank(folder, tmp_path, kind):
    import matplotlib.image

    report = BUILDERS[kind](load_results(folder))
    page = report.write(tmp_path / f"{kind}.html")
    png = tmp_path / f"{kind}.png"
    screenshot(page, png, tmp_path / "profile")
    image = matplotlib.image.imread(png)
    assert image.shape[:2] == (1600, WIDTH_PX)
    grey = image[..., :3].mean(axis=2)
    # a blank page is one colour; a report has text, tables and plots over its first screen
    dark = grey < 0.5
    assert dark.mean() > 0.01, f"{kind}: only {dark.mean():.4f} of the screenshot is dark"
    rows_with_ink = dark.any(axis=1).mean()
    assert rows_with_ink > 0.3, f"{kind}: ink on {rows_with_ink:.2f} of the rows"
    assert np.std(grey) > 0.05


@pytest.mark.parametrize("kind", list(BUILDERS))
def test_page_fits_1400_px_and_shows_every_plot(folder, tmp_path, kind):
    report = BUILDERS[kind](load_results(folder))
    page = report.write(tmp_path / f"{kind}.html")
    probe = layout_probe(page, tmp_path / "profile")
    # no horizontal scrollbar: the document is no wider than the window's content area
    assert probe["scroll"] <= probe["client"] <= WIDTH_PX, probe
    assert probe["inner"] == [], probe  # nor a table behind a scroll of its own
    plots = len(report.figures) + sum(len(t) for t in report.sheets.values())
    assert plots > 0 and probe["images"] == plots == probe["decoded"], probe
