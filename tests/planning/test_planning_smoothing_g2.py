"""Curvature continuity (G2) of the repairs: clothoids, turns, and the extended check."""

import math

import numpy as np
import pytest

from wmr_opt.planning.geometry import build_free_space
from wmr_opt.planning.smoothing import check_path, cubic_spline, smooth
from wmr_opt.planning.smoothing.corners import _short_lead_half
from wmr_opt.planning.smoothing.fillet import fillet_path
from wmr_opt.planning.smoothing.pieces import Piece, half_turn, turn_pieces
from wmr_opt.planning.smoothing.tangent_circles import (
    corner_geometry,
    tangent_circle_path,
)

CORNER = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]])
#: A shallow corner (16.7 degrees): smaller than two full clothoids' turn.
SHALLOW = np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 0.3]])
ROOM = build_free_space((-1.0, -1.0, 3.0, 3.0), [], 0.0)


def test_clothoid_points_are_the_integral_of_the_heading():
    piece = Piece(np.array([0.5, -0.2]), np.array([0.6, 0.8]), 0.3, 2.0, -25.0)
    s = np.linspace(0.0, piece.length, 200001)
    heading = math.atan2(0.8, 0.6) + piece.turn(s)
    ref = piece.start + np.array([np.trapezoid(np.cos(heading), s),
                                  np.trapezoid(np.sin(heading), s)])
    assert np.allclose(piece.end(), ref, atol=1e-11)
    assert piece.end_curvature == pytest.approx(2.0 - 25.0 * 0.3)


def test_turn_pieces_join_with_continuous_heading_and_curvature():
    half = half_turn(0.1, 100.0)
    assert half.length == pytest.approx(0.1) and half.turn == pytest.approx(0.5)
    assert half.y_centre > 0.1 and 0.0 < half.x_centre < half.length
    pieces = turn_pieces(np.zeros(2), np.array([1.0, 0.0]), 1.0, half, math.pi / 2)
    assert [round(p.curvature_rate) for p in pieces] == [100, 0, -100]
    for a, b in zip(pieces[:-1], pieces[1:], strict=True):
        assert np.allclose(a.end(), b.start, atol=1e-15)
        assert a.end_curvature == pytest.approx(b.signed_curvature, abs=1e-12)
    # the turn ends heading north, tangent to x = x_c + y_c (the symmetric line)
    end = pieces[-1].end()
    assert end[0] == pytest.approx(half.x_centre + half.y_centre, abs=1e-12)
    assert pieces[-1].end_curvature == pytest.approx(0.0, abs=1e-12)


def test_small_turn_geometry_is_continuous_at_two_full_clothoids():
    full = half_turn(0.1, 100.0)
    at = corner_geometry(0.1, 100.0, 2 * full.turn)
    below = corner_geometry(0.1, 100.0, 2 * full.turn - 1e-9)
    assert below[0].radius > 0.1  # peak curvature below 1 / radius
    assert below[1] == pytest.approx(at[1], abs=1e-8)
    assert below[2] == pytest.approx(at[2], abs=1e-8)
    assert corner_geometry(0.1, math.inf, 0.3) == (half_turn(0.1, math.inf), 0.1, 0.0)


@pytest.mark.parametrize("poly", [CORNER, SHALLOW])
def test_tangent_circles_are_g2_with_bounded_rate_and_steps_without(poly):
    g2 = check_path(tangent_circle_path(poly, 0.101, max_curvature_rate_per_m2=77.0), ROOM)
    steps = check_path(tangent_circle_path(poly, 0.101, max_curvature_rate_per_m2=math.inf),
                       ROOM)
    assert g2.collision_free and g2.max_curvature_per_m <= 10.0
    assert g2.max_curvature_rate_per_m2 <= 100.0
    assert g2.max_curvature_jump_per_m <= 100.0 * 0.0005
    # arcs meeting lines: the quintic fit smears the 9.9 1/m step over a few mm
    assert steps.max_curvature_rate_per_m2 > 1000.0
    assert steps.max_curvature_jump_per_m > 0.5
    assert g2.length_m >= steps.length_m - 1e-9  # the clothoids cost a little length
    assert g2.length_m <= 1.002 * steps.length_m


def test_fillet_turns_are_g2_and_stay_within_the_deviation():
    path = fillet_path(CORNER, 0.1, max_curvature_rate_per_m2=77.0)
    check = check_path(path, ROOM)
    assert check.max_curvature_rate_per_m2 <= 100.0
    assert check.max_curvature_jump_per_m <= 100.0 * 0.0005
    s = np.linspace(0.0, path.length_m, 4001)
    dist = np.hypot(*(path.evaluate(s)[0] - CORNER[1]).T)
    assert 0.9 * 0.1 - 1e-4 <= dist.min() <= 0.9 * 0.1 + 1e-4  # DEVIATION_USE x margin
    assert check.max_curvature_per_m <= 10.0


def test_cubic_spline_results_are_unchanged():
    # a query the paper's spline already solves is answered by that spline, unchanged
    poly = np.array([[0.0, 0.0], [1.0, 0.2], [2.0, 0.0]])
    out = smooth(poly, ROOM)
    assert out.method == "cubic"
    s = np.linspace(0.0, out.path.length_m, 101)
    assert np.array_equal(out.path.evaluate(s), cubic_spline(poly).evaluate(s))


def _paper_map_query(name: str = "paper_map"):
    from pathlib import Path

    from wmr_opt.planning.geometry import free_space_of, load_map
    from wmr_opt.planning.pipeline import margin_replanner
    from wmr_opt.planning.search import Planner

    planning_map = load_map(Path(__file__).resolve().parents[2] / "studies" / "maps"
                            / f"{name}.toml")
    free = free_space_of(planning_map)
    shortest = Planner(free).query(planning_map.start, planning_map.goal)
    replan = margin_replanner(free, planning_map.goal)
    return planning_map, free, shortest, replan


def test_lead_in_line_cuts_the_first_obstacle_unless_the_corners_are_replanned():
    # paper_map with its start heading (0 deg): the line after the lead-in turn sees the
    # grown triangle from off the first leg and cuts a vertex the polyline did not touch
    from wmr_opt.planning.smoothing.tangent_circles import replanned_lead_in_path

    planning_map, free, shortest, replan = _paper_map_query()
    heading = planning_map.start_heading_rad
    assert heading == 0.0
    plain = tangent_circle_path(shortest.points, 0.101, start_heading_rad=heading,
                                max_curvature_rate_per_m2=77.0)
    assert not check_path(plain, free).collision_free
    path, poly = replanned_lead_in_path(shortest.points, 0.101, heading,
                                        lambda p: replan(0.0, p),
                                        max_curvature_rate_per_m2=77.0)
    assert np.array_equal(poly[0], shortest.points[0])
    assert np.array_equal(poly[-1], shortest.points[-1])
    assert len(poly) == len(shortest.points) + 1  # one more vertex of the triangle
    check = check_path(path, free, check_spacing_m=0.0005)
    assert check.collision_free and check.max_curvature_per_m <= 10.0
    assert check.max_curvature_rate_per_m2 <= 100.0
    assert check.max_curvature_jump_per_m <= 100.0 * 0.0005 / 4  # rate x sample step


def test_paper_map_with_start_heading_gets_a_verified_g2_path():
    planning_map, free, shortest, replan = _paper_map_query()
    out = smooth(shortest.points, free, replan, planning_map.start_heading_rad,
                 planning_map.max_curvature_per_m,
                 max_curvature_rate_per_m2=planning_map.max_curvature_rate_per_m2)
    assert out.method == "circles" and out.margin_m == 0.0
    fine = check_path(out.path, free, check_spacing_m=0.0005)
    assert fine.collision_free and fine.max_curvature_per_m <= 10.0
    assert fine.max_curvature_rate_per_m2 <= 100.0
    assert 1.0 <= fine.length_m / shortest.length_m <= 1.01
    start = out.path.evaluate(np.array([0.0]))
    assert np.allclose(start[0][0], shortest.points[0], atol=1e-12)
    assert math.atan2(start[1][0][1], start[1][0][0]) == pytest.approx(0.0, abs=1e-9)


def test_short_lead_in_turn_is_one_clothoid_from_a_lowered_start_curvature():
    full = half_turn(0.101, 77.0)
    assert _short_lead_half(full, 77.0, full.turn) is full
    short = _short_lead_half(full, 77.0, 0.25 * full.turn)
    assert short.radius > full.radius
    assert short.turn == pytest.approx(0.25 * full.turn, rel=1e-12)
    # a turn smaller than the full clothoid's still gets a chain (before: none)
    heading = math.radians(90.0)
    poly = np.array([[0.0, 0.0], [0.3, 1.0], [1.3, 1.0]])  # first leg 16.7 deg right
    path = tangent_circle_path(poly, 0.101, start_heading_rad=heading,
                               max_curvature_rate_per_m2=77.0)
    assert path is not None
    fine = check_path(path, ROOM, check_spacing_m=0.0005)
    assert fine.max_curvature_per_m <= 10.0 and fine.max_curvature_rate_per_m2 <= 100.0
    assert fine.max_curvature_jump_per_m < 0.1  # no curvature step along the path
    # it turns right, not a loop to the left: within 1 % of the polyline's length
    poly_length = float(np.sum(np.hypot(*np.diff(poly, axis=0).T)))
    assert fine.length_m <= 1.01 * poly_length
    start = path.evaluate(np.array([0.0]))
    assert math.atan2(start[1][0][1], start[1][0][0]) == pytest.approx(heading, abs=1e-9)


def test_sharp_corners_map_gets_a_verified_g2_path():
    planning_map, free, shortest, replan = _paper_map_query("sharp_corners")
    out = smooth(shortest.points, free, replan, planning_map.start_heading_rad,
                 planning_map.max_curvature_per_m,
                 max_curvature_rate_per_m2=planning_map.max_curvature_rate_per_m2)
    assert out.method == "circles" and out.margin_m == 0.0
    fine = check_path(out.path, free, check_spacing_m=0.0005)
    assert fine.collision_free and fine.max_curvature_per_m <= 10.0
    assert fine.max_curvature_rate_per_m2 <= 100.0
    assert 1.0 <= fine.length_m / shortest.length_m <= 1.01
