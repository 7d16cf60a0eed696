"""``docs/file_keys.md``: the key tables of map, camera, calibration and study files.

Each table is generated from the file's declarations (:func:`wmr_opt.config.key_rows`);
the page must hold exactly the generated tables. To regenerate it after changing a
declaration: ``WMR_OPT_UPDATE_DOCS=1 python -m pytest tests/test_docs_file_keys.py``.
"""

import os
import re
from pathlib import Path

import pytest

from wmr_opt.config import key_fields, key_rows, key_rows_markdown
from wmr_opt.planning.geometry import MapKeys
from wmr_opt.study.spec import (
    CriteriaKeys,
    MonteCarloKeys,
    RegionKeys,
    StudyKeys,
    SweepKeys,
    TuneKeys,
    WorstCaseKeys,
)
from wmr_opt.vision.localize import HomographyKeys
from wmr_opt.vision.model import CalibrationKeys, DiagnosticsKeys
from wmr_opt.vision.sensor import CameraConstants

PAGE = Path(__file__).resolve().parents[1] / "docs" / "file_keys.md"

#: block name -> (table prefix, declaration) of each generated table of the page
BLOCKS = {
    "map": [("", MapKeys)],
    "camera": [("", CameraConstants)],
    "calibration": [("calibration", CalibrationKeys), ("homography", HomographyKeys),
                    ("diagnostics", DiagnosticsKeys)],
    "study": [("study", StudyKeys), ("sweep", SweepKeys), ("montecarlo", MonteCarloKeys),
              ("worstcase", WorstCaseKeys), ("region", RegionKeys), ("tune", TuneKeys),
              ("criteria", CriteriaKeys)],
}


def _generated(block: str) -> str:
    return key_rows_markdown([row for prefix, cls in BLOCKS[block]
                              for row in key_rows(cls, prefix)])


def _pattern(block: str) -> re.Pattern:
    return re.compile(rf"(<!-- {block}-keys:begin -->\n)(.*?)(<!-- {block}-keys:end -->)",
                      re.S)


@pytest.mark.parametrize("block", list(BLOCKS))
def test_the_page_holds_the_generated_table(block):
    text = PAGE.read_text()
    match = _pattern(block).search(text)
    assert match, f"docs/file_keys.md has no {block}-keys block"
    generated = _generated(block)
    if os.environ.get("WMR_OPT_UPDATE_DOCS") and match.group(2) != generated:
        PAGE.write_text(text[:match.start(2)] + generated + text[match.end(2):])
        match = _pattern(block).search(PAGE.read_text())
    assert match.group(2) == generated, (
        f"docs/file_keys.md's {block} table is out of date: regenerate it with "
        "WMR_OPT_UPDATE_DOCS=1 python -m pytest tests/test_docs_file_keys.py")


@pytest.mark.parametrize("block", list(BLOCKS))
def test_every_declared_key_has_help_and_a_row(block):
    table = _generated(block)
    for prefix, cls in BLOCKS[block]:
        for name, spec, _default, _required in key_fields(cls):
            assert f"`{prefix + '.' if prefix else ''}{name}`" in table
            assert spec.help, f"{prefix}.{name} has no help text"
