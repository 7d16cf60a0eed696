"""``studies/paper.toml`` is the paper's set-up with every key written out (README)."""

from __future__ import annotations

import tomllib
from pathlib import Path

from wmr_opt.config import key_fields
from wmr_opt.sim.references import REFERENCE_KINDS
from wmr_opt.sim.scenario import TABLES, load_scenario

PAPER = Path(__file__).resolve().parents[1] / "studies" / "paper.toml"

#: Tables left out (the header says why): they take their defaults.
LEFT_OUT = {"nominal", "samples", "measurement", "estimator"}


def _doc() -> dict:
    return tomllib.loads(PAPER.read_text())


def test_every_key_of_every_table_it_has_is_written_out():
    doc = _doc()
    assert set(TABLES) - set(doc) == LEFT_OUT
    for name, cls in TABLES.items():
        if name in LEFT_OUT or name == "reference":
            continue
        missing = [k for k, *_ in key_fields(cls) if k not in doc[name]]
        assert not missing, f"[{name}] of {PAPER} lacks {', '.join(missing)}"
    kind = doc["reference"]["kind"]
    missing = [k for k, *_ in key_fields(REFERENCE_KINDS[kind]) if k not in doc["reference"]]
    assert not missing, f"[reference] ({kind}) lacks {', '.join(missing)}"


def test_the_tables_left_out_are_said_and_default():
    header = PAPER.read_text().split("\n\n[")[0]
    for name in LEFT_OUT:
        assert name in header, f"the header does not say why {name} is left out"
    scenario = load_scenario(PAPER)
    assert scenario.sample_count == 1
    assert scenario.measurement_record()["model"] == "ideal"


def test_it_cites_the_equations_page_that_exists():
    text = PAPER.read_text()
    assert "EQUATIONS.md" not in text
    assert "docs/equations.md §1c" in text
    equations = PAPER.parents[1] / "docs" / "equations.md"
    assert "### 1c." in equations.read_text()
