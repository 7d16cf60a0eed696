"""The smoothing's tuning constants live in one declared table (issue 23)."""

import ast
import dataclasses
from pathlib import Path

import pytest

import wmr_opt.planning.smoothing as smoothing
from wmr_opt.planning.smoothing.constants import TUNING, Constant, Tuning, table

PACKAGE = Path(smoothing.__file__).parent


def test_every_constant_has_a_unit_and_a_reason():
    rows = table()
    assert len(rows) == len(dataclasses.fields(Tuning)) >= 29
    assert all(isinstance(r, Constant) for r in rows)
    for r in rows:
        assert r.unit.strip(), r.name
        assert len(r.reason.split()) >= 5, r.name  # a reason, not a label
        assert r.value == getattr(TUNING, r.name)


def test_the_table_is_frozen():
    with pytest.raises(dataclasses.FrozenInstanceError):
        TUNING.max_length_ratio = 2.0  # type: ignore[misc]


def test_no_module_defines_a_tuning_constant_of_its_own():
    """No module-level UPPER_CASE number (or tuple of numbers) outside constants.py."""
    found = []
    for path in sorted(PACKAGE.glob("*.py")):
        if path.name == "constants.py":
            continue
        for node in ast.parse(path.read_text()).body:
            targets = node.targets if isinstance(node, ast.Assign) else \
                [node.target] if isinstance(node, ast.AnnAssign) else []
            for t in targets:
                name = getattr(t, "id", "")
                if name.lstrip("_").isupper() and node.value is not None:
                    try:
                        value = ast.literal_eval(node.value)
                    except ValueError:
                        continue  # an expression of other names (an alias), not a number
                    if isinstance(value, int | float | tuple):
                        found.append(f"{path.name}:{name}")
    assert found == []


def test_the_public_names_are_the_table_s_values():
    from wmr_opt.planning.smoothing.smooth import MAX_LENGTH_RATIO

    assert MAX_LENGTH_RATIO == TUNING.max_length_ratio == 1.01
    assert smoothing.DEFAULT_MAX_CURVATURE_RATE_PER_M2 \
        == TUNING.default_max_curvature_rate_per_m2 == 100.0
    assert TUNING.least_curvature_stations == 4 * (TUNING.least_stations - 1) + 1
