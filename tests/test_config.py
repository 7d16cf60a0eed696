"""Config keys declared once: reader, Python-side checks, dump and docs from one field."""

import math
from dataclasses import dataclass

import numpy as np
import pytest

from wmr_opt.config import (
    REQUIRED,
    Table,
    check_fields,
    json_ready,
    key,
    key_rows,
    read_table,
    table_values,
)
from wmr_opt.errors import ConfigError


@dataclass(frozen=True)
class Demo:
    """A config table for the tests.

    Parameters
    ----------
    name, gain, pair, count, flag, mode, cap, points
        Keys of every kind.
    """

    name: str = key(REQUIRED, "string", help="a required string")
    gain: float = key(2.0, "number", unit="1/s", minimum=0, exclusive=True, help="a gain")
    pair: tuple[float, float] = key((1.0, 2.0), "vector", length=2, unit="m", scalar_ok=True,
                                    help="a pair")
    count: int = key(3, "integer", minimum=1, help="a count")
    flag: bool = key(False, "boolean", help="a flag")
    mode: str = key("a", "string", choices=("a", "b"), help="a choice")
    cap: float | None = key(None, "number", unit="N m", minimum=0, optional=True,
                            help="an optional bound")
    points: tuple = key(((0.0, 0.0), (1.0, 1.0)), "points", min_count=2, help="points")

    def __post_init__(self) -> None:
        check_fields(self, "demo")


def test_reader_fills_defaults_and_normalises():
    d = read_table(Demo, Table({"name": "x", "gain": 3, "pair": 0.5}, "demo"))
    assert d == Demo("x", 3.0, (0.5, 0.5))
    assert isinstance(d.gain, float) and d.pair == (0.5, 0.5) and d.cap is None
    assert table_values(d) == {"name": "x", "gain": 3.0, "pair": [0.5, 0.5], "count": 3,
                               "flag": False, "mode": "a",
                               "points": [[0.0, 0.0], [1.0, 1.0]]}  # None left out
    # the dump reads back to the same object
    assert read_table(Demo, Table(table_values(d), "demo")) == d


@pytest.mark.parametrize(("data", "message"), [
    ({}, "demo.name: required key is missing"),
    ({"name": "x", "gain": 0}, "demo.gain: expected a finite number [1/s] > 0, got 0"),
    ({"name": "x", "gain": math.inf}, "demo.gain: expected a finite number"),
    ({"name": "x", "pair": [1, 2, 3]}, "demo.pair: expected a number or a list of 2"),
    ({"name": "x", "count": 0}, "demo.count: expected an integer >= 1, got 0"),
    ({"name": "x", "count": 1.5}, "demo.count: expected an integer"),
    ({"name": "x", "flag": 1}, "demo.flag: expected true or false, got 1"),
    ({"name": "x", "mode": "c"}, "demo.mode: expected one of 'a', 'b', got 'c'"),
    ({"name": "x", "cap": -1}, "demo.cap: expected a finite number [N m] >= 0"),
    ({"name": "x", "points": [[0, 0]]}, "demo.points: expected a list of at least 2"),
    ({"name": "x", "gian": 1}, "demo.gian: unknown key (known keys here: cap, count"),
])
def test_reader_names_the_key_and_what_was_expected(data, message):
    with pytest.raises(ConfigError) as err:
        read_table(Demo, Table(data, "demo"))
    assert str(err.value).startswith(message)


def test_python_values_get_the_same_checks_and_messages():
    with pytest.raises(ConfigError, match=r"^demo.gain: expected a finite number \[1/s\] > 0"):
        Demo("x", gain=-1.0)
    d = Demo("x", pair=np.array([3, 4]), points=np.array([[0, 0], [2, 2]]))
    assert d.pair == (3.0, 4.0) and d.points == ((0.0, 0.0), (2.0, 2.0))


def test_base_supplies_the_defaults():
    base = Demo("base", gain=9.0)
    d = read_table(Demo, Table({"count": 5}, "demo"), base=base)
    assert d.name == "base" and d.gain == 9.0 and d.count == 5


def test_documentation_rows_come_from_the_declaration():
    rows = {r[0]: r[1:] for r in key_rows(Demo, "demo")}
    assert rows["demo.name"] == ("required", "", "a required string")
    assert rows["demo.gain"] == ("2.0", "1/s", "a gain")
    assert rows["demo.mode"][1] == '"a" \\| "b"'
    assert rows["demo.cap"][0] == "none"


def test_json_ready_is_strict_json():
    value = {"a": np.array([1.0, np.nan]), "b": (np.float64(np.inf), 2),
             "c": np.array([True, False]), "d": np.int64(3)}
    assert json_ready(value) == {"a": [1.0, None], "b": [None, 2], "c": [True, False],
                                 "d": 3}


def test_dump_toml_quotes_dotted_keys_and_writes_inline_tables():
    import tomllib

    from wmr_opt.config import dump_toml

    doc = {"sweep": {"measurement.latency_s": [0.0, 0.02],
                     "axes": {"estimator": {"values": [{"estimator.kind": "ekf",
                                                        "estimator.predict": True}]}}},
           "a b": {"x": 1}}
    assert tomllib.loads(dump_toml(doc)) == doc
