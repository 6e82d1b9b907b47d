"""A headless-browser screenshot of each report, checked for being non-blank.

Needs Debian's chromium (scripts/setup.d/40-chromium.sh installs it); skipped, with the
reason, only when no chromium is on PATH.
"""

from __future__ import annotations

import shutil
import subprocess

import numpy as np
import pytest

import reports_fixture as fx
from deckmark.reports.layout import build_layout_report
from deckmark.reports.lens import build_lens_report
from deckmark.reports.load import load_results
from deckmark.reports.sweep import build_sweep_report
from deckmark.reports.thesis import build_thesis_report

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
pytestmark = pytest.mark.skipif(CHROMIUM is None, reason="chromium not installed (scripts/setup.d/40-chromium.sh "
                                                          "installs it as root: apt-get install chromium)")

BUILDERS = {"layout": build_layout_report, "sweep": build_sweep_report, "lens": build_lens_report,
            "thesis": build_thesis_report}


def screenshot(page, png, profile):
    cmd = [CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
           "--disable-background-networking", "--disable-component-update", "--disable-sync",
           f"--user-data-dir={profile}", f"--screenshot={png}", "--window-size=1200,1600", page.as_uri()]
    subprocess.run(cmd, check=True, capture_output=True, timeout=120)


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    configs = fx.sweep_configs()[:4]
    return fx.write_folder(tmp_path_factory.mktemp("run"), fx.make_tables(configs=configs))


@pytest.mark.parametrize("kind", list(BUILDERS))
def test_screenshot_is_not_blank(folder, tmp_path, kind):
    import matplotlib.image

    page = BUILDERS[kind](load_results(folder)).write(tmp_path / f"{kind}.html")
    png = tmp_path / f"{kind}.png"
    screenshot(page, png, tmp_path / "profile")
    image = matplotlib.image.imread(png)
    assert image.shape[:2] == (1600, 1200)
    grey = image[..., :3].mean(axis=2)
    # a blank page is one colour; a report has text, tables and plots over its first screen
    dark = grey < 0.5
    assert dark.mean() > 0.01, f"{kind}: only {dark.mean():.4f} of the screenshot is dark"
    rows_with_ink = dark.any(axis=1).mean()
    assert rows_with_ink > 0.3, f"{kind}: ink on {rows_with_ink:.2f} of the rows"
    assert np.std(grey) > 0.05
