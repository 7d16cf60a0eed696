"""Unit tests of the smoothing's parts: polylines, pieces, fillets and tangent circles."""

import math

import numpy as np
import pytest

from wmr_opt.planning.smoothing.constants import TUNING
from wmr_opt.planning.smoothing.fillet import (
    _fillet_pieces,
    _fillet_radii,
    _merge_chains,
    lead_in_arc,
)
from wmr_opt.planning.smoothing.pieces import Piece, left_normal, pieces_path
from wmr_opt.planning.smoothing.spline import polyline_turns
from wmr_opt.planning.smoothing.tangent_circles import (
    _CircleLayout,
    _corner_groups,
    _initial_centres,
    _place_circles,
    _solve_circles,
    _tangent_chain,
)

#: Two left turns of 45 degrees 0.028 m apart (a grown obstacle corner's chain).
CHAIN = np.array([[0.0, 0.0], [1.0, 0.0], [1.02, 0.02], [1.02, 1.0]])
#: One left turn of 90 degrees.
CORNER = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]])


def _end(piece: Piece) -> np.ndarray:
    return piece.at(np.array([piece.length]))[0]


def _assert_connected(pieces: list[Piece], start, goal) -> None:
    assert np.allclose(pieces[0].start, start, atol=1e-12)
    for a, b in zip(pieces[:-1], pieces[1:], strict=True):
        assert np.allclose(_end(a), b.start, atol=1e-12)
    assert np.allclose(_end(pieces[-1]), goal, atol=1e-12)


def test_polyline_turns_of_a_u_shape():
    seg_len, unit, turn = polyline_turns(np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 2.0],
                                                   [0.0, 2.0]]))
    assert np.array_equal(seg_len, [1.0, 2.0, 1.0])
    assert np.array_equal(unit, [[1.0, 0.0], [0.0, 1.0], [-1.0, 0.0]])
    assert turn == pytest.approx([0.0, math.pi / 2, math.pi / 2, 0.0], abs=1e-15)


def test_piece_arcs_turn_by_the_sign_of_their_curvature():
    assert np.array_equal(left_normal(np.array([1.0, 2.0])), [-2.0, 1.0])
    for k, end in ((1.0, [1.0, 1.0]), (-1.0, [1.0, -1.0])):
        arc = Piece(np.zeros(2), np.array([1.0, 0.0]), math.pi / 2, k)
        assert np.allclose(_end(arc), end, atol=1e-15)
    line = Piece(np.array([1.0, 1.0]), np.array([0.0, 1.0]), 2.0, 0.0)
    assert np.array_equal(_end(line), [1.0, 3.0])


def test_pieces_path_ends_at_the_goal_and_skips_empty_pieces():
    line = Piece(np.zeros(2), np.array([1.0, 0.0]), 1.0, 0.0)
    arc = Piece(np.array([1.0, 0.0]), np.array([1.0, 0.0]), math.pi / 4, 2.0)
    goal = np.array([1.5, 0.5])
    path = pieces_path([line, arc], goal, 0.005)
    assert path.length_m == pytest.approx(1.0 + math.pi / 4, rel=1e-12)
    d = path.evaluate(np.array([0.0, 0.5, path.length_m]))
    assert np.array_equal(d[0, 2], goal)
    assert np.allclose(d[0, :2], [[0.0, 0.0], [0.5, 0.0]], atol=1e-9)
    assert np.allclose(d[1, 2], [0.0, 1.0], atol=1e-9)  # the arc ends heading north
    empty = Piece(np.array([1.0, 0.0]), np.array([1.0, 0.0]), 0.0, 0.0)
    same = pieces_path([line, empty, arc], goal, 0.005)
    assert np.array_equal(same.evaluate(np.array([0.3, 1.2]))[0],
                          path.evaluate(np.array([0.3, 1.2]))[0])


def test_lead_in_arc_ends_aimed_at_its_target():
    start, target, radius = np.zeros(2), np.array([1.0, 1.0]), 0.2
    assert lead_in_arc(start, 0.0, np.array([2.0, 0.0]), radius) == ([], start)
    assert lead_in_arc(start, 0.0, np.array([0.0, 0.1]), 0.05 * 2) is None  # at the centre
    for reverse in (False, True):
        pieces, end = lead_in_arc(start, 0.0, target, radius, reverse)
        (arc,) = pieces
        assert np.allclose(_end(arc), end, atol=1e-12)
        assert math.copysign(1.0, arc.signed_curvature) == (-1.0 if reverse else 1.0)
        assert abs(arc.signed_curvature) == 1.0 / radius
        ang = arc.signed_curvature * arc.length
        tangent = np.array([math.cos(ang), math.sin(ang)])
        to = (target - end) / np.hypot(*(target - end))
        assert tangent @ to == pytest.approx(1.0, abs=1e-12)


def test_fillet_radius_uses_the_margin_or_the_legs():
    _unit, radius, tan_half, turn = _fillet_radii(CORNER, np.zeros(3), 0.01)
    assert radius[0] == radius[2] == 0.0
    assert turn[1] == pytest.approx(math.pi / 2)
    deviation = radius[1] * (1.0 / math.cos(math.pi / 4) - 1.0)
    assert deviation == pytest.approx(TUNING.deviation_use * 0.01, rel=1e-12)
    # a huge margin: the fillets of a 0.1 m step share its middle leg half and half
    step = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 0.1], [0.0, 0.1]])
    _unit, radius, tangent, _turn = _fillet_radii(step, np.zeros(4), 1.0)
    assert tangent[1] == pytest.approx(0.05, rel=1e-12)
    assert tangent[1] + tangent[2] <= 0.1 + 1e-12
    assert tangent[1] == pytest.approx(radius[1] * math.tan(math.pi / 4), rel=1e-12)


def test_fillet_pieces_are_connected_and_round_the_corner():
    unit, radius, tan_half, turn = _fillet_radii(CORNER, np.zeros(3), 0.01)
    pieces = _fillet_pieces(CORNER, unit, radius, tan_half, turn)
    assert [p.signed_curvature == 0.0 for p in pieces] == [True, False, True]
    _assert_connected(pieces, CORNER[0], CORNER[-1])
    r = radius[1]
    assert sum(p.length for p in pieces) == pytest.approx(2.0 - 2 * r + r * math.pi / 2)


def test_close_corners_merge_into_their_apex_with_slack():
    pts, slack = _merge_chains(CHAIN, 0.125)
    assert np.allclose(pts, [[0.0, 0.0], [1.02, 0.0], [1.02, 1.0]], atol=1e-15)
    assert slack == pytest.approx([0.0, 0.02 / math.sqrt(2), 0.0], abs=1e-15)
    far = np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 1.0], [2.0, 2.0]])  # 1.4 m apart
    pts, slack = _merge_chains(far, 0.125)
    assert np.array_equal(pts, far) and not np.any(slack)


def test_corner_groups():
    assert _corner_groups(CHAIN, 0.125) == [(1, 2, 1.0)]
    s_bend = np.array([[0.0, 0.0], [1.0, 0.0], [1.02, 0.02], [2.0, 0.02]])
    assert _corner_groups(s_bend, 0.125) == [(1, 1, 1.0), (2, 2, -1.0)]
    with_straight = np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0], [2.0, 1.0]])
    assert _corner_groups(with_straight, 0.125) == [(2, 2, 1.0)]


def test_initial_centres_contain_their_group():
    _seg, unit, _turn = polyline_turns(CHAIN)
    (centre,) = _initial_centres(CHAIN, [(1, 2, 1.0)], unit, 0.125, 1e-4)
    dist = np.hypot(*(CHAIN[1:3] - centre).T)
    assert np.max(dist) <= 0.125 - 1e-4
    spread = 0.02 / math.sqrt(2)  # of the two vertices from their mean
    mid = CHAIN[1:3].mean(axis=0)
    assert np.hypot(*(centre - mid)) == pytest.approx(0.125 - 1e-4 - spread, rel=1e-12)
    assert centre[0] < 1.01 and centre[1] > 0.01  # inside the left turn
    assert _initial_centres(CHAIN, [(1, 2, 1.0)], unit, 0.01, 1e-4) is None


def test_circle_layout_variables_round_trip():
    _seg, unit, turn = polyline_turns(CHAIN)
    groups = [(1, 2, 1.0)]
    centres0 = _initial_centres(CHAIN, groups, unit, 0.125, 1e-4)
    layout = _CircleLayout.of(CHAIN, groups, turn, 0.125, 1e-4, centres0)
    assert layout.m == 1 and layout.turns == pytest.approx([math.pi / 2])
    x0 = layout.initial((False, False))
    assert np.array_equal(layout.decode(x0, (False, False)), np.array(centres0))
    assert np.all(layout.containment(x0, (False, False)) >= -1e-12)
    for attach in ((True, False), (False, True)):
        x = layout.initial(attach)
        assert len(x) == 1  # the single circle is fixed by one angle
        end = CHAIN[0] if attach[0] else CHAIN[-1]
        centre = layout.decode(x, attach)[0]
        assert np.hypot(*(end - centre)) == pytest.approx(0.125, rel=1e-12)


def test_tangent_chain_without_circles_is_the_straight_line():
    length, pieces = _tangent_chain(np.zeros(2), np.array([3.0, 4.0]), np.zeros((0, 2)),
                                    np.zeros(0), np.zeros(0), 0.1)
    assert length == 5.0 and len(pieces) == 1 and pieces[0].signed_curvature == 0.0


def test_placed_circle_goes_round_the_outside_of_the_corner():
    _seg, unit, turn = polyline_turns(CORNER)
    groups = _corner_groups(CORNER, 0.125)
    centres0 = _initial_centres(CORNER, groups, unit, 0.125, 1e-4)
    layout = _CircleLayout.of(CORNER, groups, turn, 0.125, 1e-4, centres0)
    found, backward = _place_circles(layout, (False, False), None)
    assert backward is None
    length, pieces = found
    assert [p.signed_curvature for p in pieces] == [0.0, 8.0, 0.0]
    _assert_connected(pieces, CORNER[0], CORNER[-1])
    assert length == pytest.approx(sum(p.length for p in pieces), rel=1e-12)
    assert length > 2.0  # longer than the polyline: the corner is inside the arc
    # no longer than the symmetric circle through the corner (SLSQP minimises the length)
    r_in = 0.125 - 1e-4
    symmetric = np.array([[1.0 - r_in / math.sqrt(2), r_in / math.sqrt(2)]])
    sym_length, _ = _tangent_chain(CORNER[0], CORNER[-1], symmetric, np.ones(1),
                                   np.array([math.pi / 2]), 0.125)
    assert length <= sym_length + 1e-12
    centre = pieces[1].start + left_normal(pieces[1].direction) / 8.0
    assert np.hypot(*(CORNER[1] - centre)) <= 0.125 - 1e-4 + 1e-9
    best, _ = _solve_circles(CORNER, groups, unit, turn, 0.125, 1e-4, None)
    assert best[0] == length
