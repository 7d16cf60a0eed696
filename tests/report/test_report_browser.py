"""The study report renders in a real browser: headless Chromium, no missing image, no
console message, and a screenshot that is not blank.

Chromium is Debian's ``chromium`` package; ``.ci/run`` installs it where it is missing.
The page is copied next to itself with a small script appended that reports, after the
load event, every image that did not decode; the screenshot goes to the test's temporary
folder.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from PIL import Image

from wmr_opt.cli import cli

STUDIES = Path(__file__).resolve().parents[2] / "studies"


@pytest.fixture(scope="module")
def study_page(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("browser") / "camera"
    res = CliRunner().invoke(cli, ["study", "run", str(STUDIES / "camera_loop_smoke.toml"),
                                   "--out", str(out), "--quiet"])
    assert res.exit_code == 0, res.output
    return out / "report" / "index.html"


def test_the_study_report_renders_with_every_image_and_no_console_message(study_page, tmp_path,
                                                                          render_page):
    shot = tmp_path / "report.png"
    messages = render_page(study_page, shot)
    checked = [m for m in messages if m.startswith("CHECKED")]
    assert checked, messages  # the check ran after the load event
    n_images = int(checked[0].split()[1])
    assert n_images >= 3 and checked[0].endswith(" 0 missing"), checked
    assert [m for m in messages if not m.startswith("CHECKED")] == []
    pixels = np.asarray(Image.open(shot).convert("L"))
    assert pixels.shape[1] == 1280 and pixels.std() > 10  # drawn, not a blank page


def test_the_check_sees_a_missing_image_and_a_console_error(tmp_path, render_page):
    page = tmp_path / "bad.html"
    page.write_text('<!DOCTYPE html><html><body><img src="nowhere.png">'
                    '<script>console.error("boom")</script></body></html>')
    messages = render_page(page, tmp_path / "bad.png")
    assert "MISSING IMAGE nowhere.png" in messages and "boom" in messages
