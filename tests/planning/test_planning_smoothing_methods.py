"""The smoothing's methods are typed (a StrEnum) and chosen by one table (issue 23)."""

import json

import numpy as np

from wmr_opt.planning.geometry import build_free_space
from wmr_opt.planning.smoothing import smooth
from wmr_opt.planning.smoothing.methods import Method
from wmr_opt.planning.smoothing.smooth import CHOOSER


def test_a_method_is_its_string_everywhere_a_report_writes_it():
    assert [str(m) for m in Method] == ["cubic", "circles", "fillet", "stops", "polyline",
                                        "hold"]
    assert Method.STOPS == "stops" and "stops" == Method.STOPS
    assert Method.POLYLINE in ("polyline", "stops")
    assert f"{Method.CIRCLES}" == "circles"
    assert "%s" % Method.FILLET == "fillet"  # noqa: UP031 -- as logging formats it
    assert json.dumps({"smoothing": Method.CUBIC}) == '{"smoothing": "cubic"}'
    assert Method("hold") is Method.HOLD


def test_the_chooser_is_a_table_of_typed_steps_ending_in_the_polyline():
    methods = [step.method for step in CHOOSER]
    assert all(isinstance(m, Method) for m in methods)
    assert methods[0] == Method.CUBIC and methods[-1] == Method.POLYLINE
    assert methods.index(Method.CIRCLES) < methods.index(Method.FILLET) \
        < methods.index(Method.STOPS)
    assert all(callable(step.candidates) for step in CHOOSER)


def test_smooth_returns_a_typed_method():
    square = np.array([[1.5, 1.5], [2.5, 1.5], [2.5, 2.5], [1.5, 2.5]])
    free = build_free_space((0.0, 0.0, 4.0, 4.0), [square], 0.1, 8)
    out = smooth(np.array([[0.5, 0.5], [3.5, 0.5], [3.5, 3.5]]), free)
    assert isinstance(out.method, Method)
    assert out.method in (Method.CUBIC, Method.CIRCLES)
    assert out.check.collision_free
