"""Unit tests of the smoothing driver's parts: margins, candidates, the two repair loops."""

import math

import numpy as np
import pytest

from wmr_opt.planning.geometry import build_free_space
from wmr_opt.planning.smoothing import PathCheck, SmoothedPath, cubic_spline
from wmr_opt.planning.smoothing.smooth import (
    _aim_lead_in,
    _Candidates,
    _circle_repair,
    _default_margins,
    _margin_repair,
)

#: An empty 3 m x 2 m room, walls grown by 0.1 m.
FREE = build_free_space((0.0, 0.0, 3.0, 2.0), [], 0.1)
L_PATH = np.array([[0.5, 0.5], [2.5, 0.5], [2.5, 1.5]])


def _fake(kappa: float, length: float) -> SmoothedPath:
    return SmoothedPath(None, "fake", PathCheck(True, 0.1, kappa, length), 0.0, L_PATH)


def test_default_margins_from_the_sharpest_corner():
    # a right angle and fillets of 0.125 m: 0.0575 m, rounded up to 1e-4 m * 2^10
    base = 0.1024
    assert _default_margins(L_PATH, 0.125) == pytest.approx(
        (base, 2 * base, 4 * base, base / 4, base / 16, 8 * base, 16 * base), rel=1e-15)
    assert _default_margins(L_PATH[:2], 0.125)[0] == pytest.approx(1e-4, rel=1e-15)
    sharp = np.array([[0.0, 0.0], [1.0, 0.0], [1.0 - math.cos(0.1), math.sin(0.1)]])
    turn_120 = np.array([[0.0, 0.0], [1.0, 0.0],
                         [1.0 + math.cos(math.radians(120)), math.sin(math.radians(120))]])
    assert _default_margins(sharp, 0.125) == _default_margins(turn_120, 0.125)  # capped


def test_candidates_rank_within_both_bounds_then_curvature_then_length():
    cands = _Candidates(FREE, 10.0, 2.0)
    too_bent, too_long = _fake(12.0, 1.0), _fake(5.0, 3.0)
    cands.found = [too_bent, too_long]
    assert cands.best() is too_long  # the curvature bound before the length bound
    ok_long, ok_short, ok_short_again = _fake(5.0, 1.9), _fake(9.0, 1.8), _fake(1.0, 1.8)
    cands.found += [ok_long, ok_short, ok_short_again]
    assert cands.best() is ok_short  # the shortest within both, the first of equals


def test_candidates_keep_only_collision_free_paths():
    cands = _Candidates(FREE, 10.0, 2.01)
    straight = cubic_spline(np.array([[0.5, 1.0], [2.5, 1.0]]))
    done = cands.consider(straight, "cubic", 0.0, L_PATH)
    assert done is not None and done.check.collision_free and cands.found == [done]
    through_wall = cubic_spline(np.array([[0.5, 1.0], [2.95, 1.0]]))
    assert cands.consider(through_wall, "cubic", 0.0, L_PATH) is None
    assert len(cands.found) == 1
    too_long = _Candidates(FREE, 10.0, 1.5)
    assert too_long.consider(straight, "cubic", 0.0, L_PATH) is None
    assert len(too_long.found) == 1  # kept as a fallback


def test_circle_repair_needs_a_corner():
    cands = _Candidates(FREE, 10.0, 2.0)
    assert _circle_repair(L_PATH[:2], cands, 10.0, None) is None and not cands.found
    done = _circle_repair(L_PATH, _Candidates(FREE, 10.0, 3.03), 10.0, None)
    assert done.method == "circles" and done.margin_m == 0.0
    assert done.check.collision_free and done.check.max_curvature_per_m <= 10.0


def test_margin_repair_tries_the_margins_in_order_until_one_fits():
    calls = []

    def replan(margin, start):
        calls.append((margin, start))
        return None if margin == 0.01 else L_PATH

    cands = _Candidates(FREE, 10.0, 3.03)
    assert _margin_repair(cands, replan, (0.01, 0.02, 0.1, 0.2), (0.5, 0.5), 0.125, None,
                          math.inf)
    assert calls == [(0.01, (0.5, 0.5)), (0.02, (0.5, 0.5)), (0.1, (0.5, 0.5))]
    # 0.02 m allows only a fillet of 0.043 m radius: too bent, kept, the next one tried;
    # with and without merged chains it is the same path, verified and kept once
    assert [(c.method, c.margin_m) for c in cands.found] == [("fillet", 0.02),
                                                            ("fillet", 0.1)]
    assert cands.found[0].check.max_curvature_per_m > 10.0
    assert cands.found[-1].check.max_curvature_per_m <= 10.0
    assert not _margin_repair(_Candidates(FREE, 10.0, 3.03), lambda m, s: None,
                              (0.01, 0.02), (0.5, 0.5), 0.125, None, math.inf)


def test_aim_lead_in_replans_from_the_end_of_the_arc():
    starts = []

    def replan_from(p):
        starts.append(p)
        return np.vstack([p, L_PATH[1:]])

    # heading straight at the first corner: no arc, no re-plan
    assert _aim_lead_in(L_PATH, 0.0, 0.1, replan_from) is L_PATH and not starts
    out = _aim_lead_in(L_PATH, math.pi / 2, 0.1, replan_from)
    assert np.array_equal(out, L_PATH) and len(starts) == 1
    centre = L_PATH[0] + [0.1, 0.0]  # turning right from north towards the corner
    assert np.hypot(*(np.array(starts[0]) - centre)) == pytest.approx(0.1, rel=1e-12)
