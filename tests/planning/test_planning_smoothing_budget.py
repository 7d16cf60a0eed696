"""The smoother's speed-ups that change its work, not its checks (issue 14).

The containment Jacobian against finite differences, the optimiser's work budget, the
early exit of the verification for a path that leaves the free space, and a query cut
short by its budget still returning a verified path.
"""

import dataclasses
import importlib
import math

import numpy as np
import pytest
import shapely
from scipy.optimize._numdiff import approx_derivative
from threadpoolctl import threadpool_info

from wmr_opt.planning.geometry import build_free_space
from wmr_opt.planning.maps import random_free_points, random_obstacles
from wmr_opt.planning.pipeline import MarginPlanners
from wmr_opt.planning.search import Planner
from wmr_opt.planning.smoothing import check_path, cubic_spline, smooth
from wmr_opt.planning.smoothing.budget import (
    MeteredRun,
    WorkBudget,
    batch_cost,
)
from wmr_opt.planning.smoothing.constants import TUNING
from wmr_opt.planning.smoothing.spline import polyline_turns
from wmr_opt.planning.smoothing.tangent_circles import (
    _CircleLayout,
    _corner_groups,
    _initial_centres,
    _place_circles,
)

smooth_module = importlib.import_module("wmr_opt.planning.smoothing.smooth")

#: Four corners turning either way, each its own circle at 0.101 m.
ZIGZAG = np.array([[0.0, 0.0], [1.0, 0.05], [1.05, 0.1], [2.0, 0.5], [2.5, 1.5],
                   [3.0, 1.4]])
ATTACH = [(False, False), (True, False), (False, True), (True, True)]


def _layout(pts: np.ndarray, radius: float = 0.101) -> _CircleLayout:
    _seg, unit, turn = polyline_turns(pts)
    groups = _corner_groups(pts, radius)
    centres0 = _initial_centres(pts, groups, unit, radius, 1e-4)
    return _CircleLayout.of(pts, groups, turn, radius, 1e-4, centres0, 77.0)


@pytest.mark.parametrize("attach", ATTACH)
def test_containment_jacobian_matches_central_differences(attach):
    layout = _layout(ZIGZAG)
    assert layout.m == 4
    rng = np.random.default_rng(3)
    x = layout.initial(attach) + rng.normal(scale=1e-3, size=len(layout.initial(attach)))
    exact = layout.containment_jacobian(x, attach)
    numeric = approx_derivative(lambda y: layout.containment(y, attach), x,
                                method="3-point")
    assert exact.shape == (len(layout.stacked), len(x))
    assert np.max(np.abs(exact - numeric)) < 1e-9


def test_metered_run_charges_every_evaluation_and_stops_when_spent():
    budget = WorkBudget(10.0)
    run = MeteredRun(lambda x, k: k * float(x @ x), map, budget)
    assert run.fun(np.array([1.0, 2.0]), 2.0) == 10.0
    assert budget.spent == 1.0 and budget.evaluations == 9.0
    assert list(run.workers(lambda x: float(x), [1.0, 2.0, 3.0])) == [1.0, 2.0, 3.0]
    assert budget.spent == 1.0 + batch_cost(3) and not budget.exhausted
    run.callback(None)  # budget left: the run goes on
    budget.spend(budget.evaluations)
    assert budget.exhausted
    with pytest.raises(StopIteration):
        run.callback(None)
    free = MeteredRun(lambda x: 1.0, map, None)  # no budget: nothing charged or stopped
    assert free.fun(0.0) == 1.0
    free.callback(None)


def test_metered_run_stops_after_consecutive_exhausted_line_searches():
    def grad(x):
        return 2.0 * x, 1.0

    run = MeteredRun(lambda x: float(x @ x), map, WorkBudget(1e6), grad)
    x = np.array([1.0, 2.0])
    assert np.array_equal(run.jac(x), 2.0 * x)
    stalled = TUNING.stalled_evaluations
    for evaluations in (stalled, stalled, 1):  # a short one resets
        for _ in range(evaluations):
            run.fun(x)
        run.callback(x)
    for _ in range(TUNING.stalled_iterations - 1):
        for _ in range(TUNING.stalled_evaluations):
            run.fun(x)
        run.callback(x)
    for _ in range(TUNING.stalled_evaluations):
        run.fun(x)
    with pytest.raises(StopIteration):
        run.callback(x)
    # without a gradient (finite differences) long line searches are not counted
    plain = MeteredRun(lambda x: float(x @ x), map, None)
    for _ in range(TUNING.stalled_iterations + 1):
        for _ in range(TUNING.stalled_evaluations):
            plain.fun(x)
        plain.callback(x)
    with pytest.raises(ValueError, match="no gradient"):
        plain.jac(x)


def test_restore_puts_slightly_violated_centres_inside_by_a_tiny_step():
    layout = _layout(ZIGZAG)
    attach = (False, False)
    x0 = layout.initial(attach)
    assert np.min(layout.containment(x0, attach)) >= -1e-16  # on the circles, to rounding
    assert layout.restore(x0, attach) is x0  # feasible: unchanged
    # every centre pushed away from its tightest vertex by 1e-8 m
    grad = layout.containment_jacobian(x0, attach)
    x = x0 - 1e-8 * np.sign(grad.sum(axis=0))
    assert np.min(layout.containment(x, attach)) < -1e-12
    fixed = layout.restore(x, attach)
    assert np.min(layout.containment(fixed, attach)) >= -1e-13
    assert 0.0 < np.max(np.abs(fixed - x)) < 1e-6


@pytest.mark.parametrize("attach", ATTACH[1:])
def test_restore_leaves_centres_far_outside_alone(attach):
    # the attached modes' starting centres leave vertices far outside their circle
    layout = _layout(ZIGZAG)
    x0 = layout.initial(attach)
    assert np.min(layout.containment(x0, attach)) < -1e-3
    assert layout.restore(x0, attach) is x0


def test_placement_stops_within_the_budget():
    layout = _layout(np.array([[0.0, 0.0], [1.0, 0.0], [1.6, 0.6], [2.6, 0.5], [3.2, 1.4]]))
    assert layout.m == 3
    unlimited = WorkBudget(10**9)
    free_run = _place_circles(layout, (False, False), None, unlimited)
    assert free_run[0] is not None
    assert _place_circles(layout, (False, False), None, WorkBudget(0)) == (None, None)
    small = WorkBudget(20.0)
    found, _back = _place_circles(layout, (False, False), None, small)
    assert 0 < small.spent < unlimited.spent
    # cut short: a chain all the same, not shorter than the full run's
    assert found is not None and found[0] >= free_run[0][0] - 1e-12


def _free(n: int, seed: int):
    bounds, obstacles = random_obstacles(n, seed)
    far = (bounds[0] - 5.0, bounds[1] - 5.0, bounds[2] + 5.0, bounds[3] + 5.0)
    return bounds, build_free_space(far, obstacles, 0.05, 8)


def _query(n: int, seed: int, k: int):
    bounds, free = _free(n, seed)
    region = free.region
    shapely.prepare(region)
    pts = random_free_points(region, bounds, 2 * k + 2, np.random.default_rng(seed))
    start, goal = tuple(pts[2 * k]), tuple(pts[2 * k + 1])
    return free, Planner(free).query(start, goal).points, MarginPlanners(free, 8), goal


def test_a_query_without_optimiser_budget_still_returns_a_verified_path(monkeypatch):
    free, shortest, margins, goal = _query(30, 11, 0)
    monkeypatch.setattr(smooth_module, "TUNING",
                        dataclasses.replace(TUNING, circle_budget_evaluations=0.0))
    out = smooth(shortest, free, margins.replanner(goal), max_curvature_rate_per_m2=100.0)
    assert out.method != "circles"  # no placement ran
    fine = check_path(out.path, free, check_spacing_m=0.0005)
    assert fine.collision_free or out.method == "polyline"
    assert out.check.collision_free
    # on a path in the free space the quick check is the full one
    assert check_path(out.path, free, curvature_outside=False) == check_path(out.path, free)


def _blas_threads() -> set[int]:
    return {i["num_threads"] for i in threadpool_info() if i["user_api"] == "blas"}


def test_margin_repair_stops_on_a_spent_budget_once_something_is_free():
    room = build_free_space((0.0, 0.0, 3.0, 2.0), [], 0.1)  # an empty room
    corner = np.array([[0.5, 0.5], [2.5, 0.5], [2.5, 1.5]])
    calls = []

    def replan(margin, start):
        calls.append(margin)
        return None if margin == 0.01 else corner

    margins = (0.01, 0.02, 0.1, 0.2)
    spent = smooth_module._Candidates(room, 10.0, 3.03, work=WorkBudget(0.0))
    # nothing free after 0.01 m (no re-plan): go on; 0.02 m gives a fillet too bent for
    # the bound, free: kept, and the spent budget stops the loop before 0.1 m
    assert not smooth_module._margin_repair(spent, replan, margins, (0.5, 0.5), 0.125,
                                            None, math.inf)
    assert calls == [0.01, 0.02] and len(spent.found) == 1
    calls.clear()
    unbounded = smooth_module._Candidates(room, 10.0, 3.03)
    assert unbounded.work.evaluations == math.inf
    assert smooth_module._margin_repair(unbounded, replan, margins, (0.5, 0.5), 0.125, None,
                                        math.inf)
    assert calls == [0.01, 0.02, 0.1]


def test_smoothing_runs_blas_on_one_thread(monkeypatch):
    free, shortest, margins, goal = _query(30, 11, 1)
    seen = []
    inner = smooth_module.check_path

    def recording(*args, **kwargs):
        seen.append(_blas_threads())
        return inner(*args, **kwargs)

    monkeypatch.setattr(smooth_module, "check_path", recording)
    before = _blas_threads()
    out = smooth(shortest, free, margins.replanner(goal), max_curvature_rate_per_m2=100.0)
    assert out.check.collision_free or out.method == "polyline"
    assert seen and all(s == {1} for s in seen)
    assert _blas_threads() == before


def test_check_outside_skips_only_the_curvature():
    _bounds, free = _free(20, 2)
    a = np.asarray(free.raw[0].centroid.coords[0]) - [1.0, 0.0]
    through = cubic_spline(np.array([a, a + [2.0, 0.0]]))  # through obstacle 0
    full = check_path(through, free)
    quick = check_path(through, free, curvature_outside=False)
    assert not full.collision_free and not quick.collision_free
    assert quick.min_clearance_m == full.min_clearance_m < 0.0
    assert quick.length_m == full.length_m
    assert math.isnan(quick.max_curvature_per_m) and not math.isnan(full.max_curvature_per_m)
    assert math.isnan(quick.max_curvature_rate_per_m2)
