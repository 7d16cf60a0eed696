"""The table of scenario keys in ``docs/scenarios.md`` is generated from the config declarations.

To regenerate it after changing a declaration: ``WMR_OPT_UPDATE_README=1 python -m pytest
tests/test_readme_keys.py``.
"""

import os
import re
from pathlib import Path

from wmr_opt.config import key_fields
from wmr_opt.planning.topp import TimingLimits
from wmr_opt.sim.references import REFERENCE_KINDS, PlanTiming
from wmr_opt.sim.scenario import TABLES, key_table_markdown

PAGE = Path(__file__).resolve().parents[1] / "docs" / "scenarios.md"
BLOCK = re.compile(r"(<!-- scenario-keys:begin -->\n)(.*?)(<!-- scenario-keys:end -->)", re.S)


def test_scenario_key_table_is_the_generated_one():
    text = PAGE.read_text()
    match = BLOCK.search(text)
    assert match, "docs/scenarios.md has no scenario-keys block"
    generated = key_table_markdown()
    if os.environ.get("WMR_OPT_UPDATE_README") and match.group(2) != generated:
        PAGE.write_text(text[:match.start(2)] + generated + text[match.end(2):])
        match = BLOCK.search(PAGE.read_text())
    assert match.group(2) == generated, (
        "docs/scenarios.md's scenario key table is out of date: regenerate it with "
        "WMR_OPT_UPDATE_README=1 python -m pytest tests/test_readme_keys.py")


def test_the_key_table_is_on_one_page_only():
    root = PAGE.parents[1]
    pages = [root / "README.md", *sorted((root / "docs").glob("*.md"))]
    holders = [p.relative_to(root).as_posix() for p in pages if BLOCK.search(p.read_text())]
    assert holders == ["docs/scenarios.md"], holders


def test_every_declared_key_is_in_the_table():
    table = key_table_markdown()
    for name, cls in TABLES.items():
        if name == "nominal":
            continue
        for key, spec, _default, _required in key_fields(cls):
            assert f"`{name}.{key}`" in table
            assert spec.help, f"{name}.{key} has no help text"
    for kind, cls in REFERENCE_KINDS.items():
        for key, _spec, _default, _required in key_fields(cls):
            assert f"`reference.{key} ({kind})`" in table
    for cls in (PlanTiming, TimingLimits):
        for key, _spec, _default, _required in key_fields(cls):
            assert f"`reference.timing.{key} (plan)`" in table
