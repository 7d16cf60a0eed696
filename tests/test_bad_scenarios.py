"""Bad scenario values end in one clear line and exit status 2, never in a traceback."""

import json
import tomllib
from pathlib import Path

import pytest
from click.testing import CliRunner
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from wmr_opt.cli import cli
from wmr_opt.config import dump_toml

STUDIES = Path(__file__).resolve().parents[1] / "studies"
BASE = tomllib.loads((STUDIES / "paper.toml").read_text())
BASE["simulation"].update(duration_s=2.0, rms_after_s=1.0)  # keep each run short
BASE["samples"] = {"count": 2, "seed": 0}
KEYS = [(table, key) for table, body in BASE.items() for key in body]

#: Values no key expects, or expects only within bounds.
VALUES = [0, -1, 0.0, -1.0, 1e-300, -1e-300, 1e300, -1e300, 1e-9, 3, "text", "", True,
          [], [1.0], [1.0, 2.0, 3.0], [[1.0, 2.0]], ["a", "b"], {}, {"x": 1},
          float("inf"), float("-inf"), float("nan"), 2**62]


def _run(tmp_path, doc):
    path = tmp_path / "scenario.toml"
    path.write_text(dump_toml(doc))
    return CliRunner().invoke(cli, ["simulate", str(path), "--json"])


def _check(res):
    assert res.exception is None or isinstance(res.exception, SystemExit), \
        f"traceback: {res.exception!r}"
    assert res.exit_code in (0, 2), res.output
    out = json.loads(res.stdout.strip().splitlines()[-1])
    if res.exit_code == 2:
        assert out["error"]["message"] and "\n" not in out["error"]["message"]
    else:
        assert out["samples"] >= 1


#: Random values of every type, bounded so that a valid run stays short.
RANDOM_VALUES = st.one_of(
    st.sampled_from(VALUES), st.floats(min_value=-1e3, max_value=1e3),
    st.floats(allow_nan=True, allow_infinity=True).filter(lambda v: abs(v) > 1e4 or v != v),
    st.integers(min_value=-2**63, max_value=2**63 - 1), st.text(max_size=4), st.booleans(),
    st.lists(st.floats(min_value=-10, max_value=10), max_size=3))


#: Keys whose random values could ask for billions of sample-steps (valid, but slow to
#: test): they get only the values of VALUES.
WORK_KEYS = {("simulation", "step_s"), ("controller", "control_period_s"),
             ("simulation", "duration_s"), ("samples", "count")}


@settings(max_examples=300, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(target=st.sampled_from(KEYS), data=st.data())
def test_a_mutated_value_gives_status_0_or_2(tmp_path, target, data):
    table, key = target
    value = data.draw(st.sampled_from(VALUES) if target in WORK_KEYS else RANDOM_VALUES)
    doc = {t: dict(b) for t, b in BASE.items()}
    doc[table][key] = value
    _check(_run(tmp_path, doc))


@pytest.mark.parametrize(("table", "key"), KEYS)
def test_every_key_with_every_bad_value_gives_status_0_or_2(tmp_path, table, key):
    for value in VALUES:
        doc = {t: dict(b) for t, b in BASE.items()}
        doc[table][key] = value
        _check(_run(tmp_path, doc))


def test_unknown_keys_and_tables_are_named(tmp_path):
    for doc in ({**BASE, "controler": {"rho": 1.0}},
                {**BASE, "controller": {**BASE["controller"], "rh0": 1.0}}):
        res = _run(tmp_path, doc)
        assert res.exit_code == 2
        message = json.loads(res.stdout)["error"]["message"]
        assert message.startswith(("controler: unknown key", "controller.rh0: unknown key"))


@pytest.mark.parametrize(("table", "key", "value", "message"), [
    ("simulation", "step_s", 1e-300, "more than the"),
    ("simulation", "duration_s", 1e300, "more than the"),
    ("samples", "count", 10**9, "more than the"),
    ("reference", "radius_m", 1e-300, "derivatives overflow"),
    ("reference", "speed_mps", 1e300, "derivatives overflow"),
])
def test_what_once_raised_a_traceback_is_one_line(tmp_path, table, key, value, message):
    doc = {t: dict(b) for t, b in BASE.items()}
    doc[table][key] = value
    res = _run(tmp_path, doc)
    assert res.exit_code == 2, res.output
    assert message in json.loads(res.stdout)["error"]["message"]


def test_an_rms_window_after_the_run_is_warned_about(tmp_path, caplog):
    doc = {t: dict(b) for t, b in BASE.items()}
    doc["simulation"]["rms_after_s"] = 5.0
    with caplog.at_level("WARNING", logger="wmr_opt.sim.scenario"):
        res = _run(tmp_path, doc)
    assert res.exit_code == 0
    assert "rms_after_s = 5 s is not before simulation.duration_s = 2 s" in caplog.text
