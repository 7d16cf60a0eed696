"""Shared test fixtures: the location of the vendored reference data in ``tests/data``."""

from __future__ import annotations

import re
import shutil
import subprocess
from collections.abc import Callable
from pathlib import Path

import pytest

REFERENCE_DATA = Path(__file__).resolve().parent / "data"
REQUIRED = (
    "calibration/tsai/cc_cd.dat",
    "calibration/tsai/ncc_cd.dat",
    "calibration/opencv_left/left01.jpg",
)


@pytest.fixture(scope="session")
def reference_data() -> Path:
    """Path of ``tests/data`` (see its README); fails loudly where a reference file is missing."""
    missing = [name for name in REQUIRED if not (REFERENCE_DATA / name).is_file()]
    if missing:
        raise FileNotFoundError(
            f"reference data missing under {REFERENCE_DATA}: {', '.join(missing)} "
            "(the files are part of the repository; restore them from git)")
    return REFERENCE_DATA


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




@pytest.fixture(scope="session")
def render_page() -> Callable[[Path, Path], list[str]]:
    """Open a page in headless Chromium with an after-load image check; its console lines.

    The page is copied next to itself with a script appended that logs ``CHECKED n images,
    k missing`` and a ``MISSING IMAGE src`` error per image that did not decode; the
    screenshot (1280 px wide) goes to the second argument.
    """
    return _render
