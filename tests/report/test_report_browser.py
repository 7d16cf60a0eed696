"""The study report renders in a real browser: headless Chromium, no missing image, no
console message, and a screenshot that is not blank.

Chromium is Debian's ``chromium`` package; ``.ci/run`` installs it where it is missing.
The page is copied next to itself with a small script appended that reports, after the
load event, every image that did not decode; the screenshot goes to the test's temporary
folder.
"""

from __future__ import annotations

import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from PIL import Image

from wmr_opt.cli import cli

STUDIES = Path(__file__).resolve().parents[2] / "studies"

_CHECK = """<script>
window.addEventListener("load", () => {
  let bad = 0;
  for (const im of document.images) {
    if (!(im.complete && im.naturalWidth > 0)) {
      bad += 1;
      console.error("MISSING IMAGE " + im.getAttribute("src"));
    }
  }
  console.log("CHECKED " + document.images.length + " images, " + bad + " missing");
});
</script>
"""


def _chromium() -> str:
    for name in ("chromium", "chromium-browser", "google-chrome"):
        path = shutil.which(name)
        if path:
            return path
    raise AssertionError("the browser test needs Chromium: apt-get install chromium "
                         "(.ci/run installs it)")


def _render(page: Path, shot: Path) -> list[str]:
    """Open ``page`` (with the check appended) headless; the page's console messages."""
    probe = page.with_name(f"_probe_{page.name}")
    probe.write_text(page.read_text().replace("</body>", _CHECK + "</body>"))
    done = subprocess.run(
        [_chromium(), "--headless=new", "--no-sandbox", "--disable-gpu",
         "--enable-logging=stderr", "--v=0", "--allow-file-access-from-files",
         "--virtual-time-budget=10000", f"--screenshot={shot}", "--window-size=1280,2400",
         probe.resolve().as_uri()],
        capture_output=True, text=True, timeout=120)
    probe.unlink()
    return [m.group(1) for m in re.finditer(r':CONSOLE[^\]]*\] "(.*?)", source', done.stderr)]


@pytest.fixture(scope="module")
def study_page(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("browser") / "camera"
    res = CliRunner().invoke(cli, ["study", "run", str(STUDIES / "camera_loop_smoke.toml"),
                                   "--out", str(out), "--quiet"])
    assert res.exit_code == 0, res.output
    return out / "report" / "index.html"


def test_the_study_report_renders_with_every_image_and_no_console_message(study_page,
                                                                          tmp_path):
    shot = tmp_path / "report.png"
    messages = _render(study_page, shot)
    checked = [m for m in messages if m.startswith("CHECKED")]
    assert checked, messages  # the check ran after the load event
    n_images = int(checked[0].split()[1])
    assert n_images >= 3 and checked[0].endswith(" 0 missing"), checked
    assert [m for m in messages if not m.startswith("CHECKED")] == []
    pixels = np.asarray(Image.open(shot).convert("L"))
    assert pixels.shape[1] == 1280 and pixels.std() > 10  # drawn, not a blank page


def test_the_check_sees_a_missing_image_and_a_console_error(tmp_path):
    page = tmp_path / "bad.html"
    page.write_text('<!DOCTYPE html><html><body><img src="nowhere.png">'
                    '<script>console.error("boom")</script></body></html>')
    messages = _render(page, tmp_path / "bad.png")
    assert "MISSING IMAGE nowhere.png" in messages and "boom" in messages
