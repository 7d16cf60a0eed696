"""Benchmark the time-optimal speed profile (cvxpy + Clarabel) against toppra 0.6.

Paths: the smoothed path of ``studies/maps/paper_map.toml`` (lines and fillet arcs: its
curvature steps become steep ramps of ``dk/ds`` in the quintic fit) and a smooth S-curve
(the paper's cubic spline through four waypoints). Both solvers get the same
constraints on the same uniform arc-length grid, evaluated by the same model
(:mod:`wmr_opt.planning.topp_model`, nominal plant, no jerk bound): the bounds of
``s'^2`` (speed, lateral acceleration, wheel speeds) and the rows
``|tangential accel| <= max`` and ``lo <= tau_R, tau_L <= hi`` at both ends of each
interval (toppra's "interpolation" discretisation is the same as ours: constant
``s''`` per interval, ``s'^2`` linear). Our duration is that of the grid optimum, before
the smoothing (which adds 0.02 s) and the checks. Two limit sets: the defaults (speed
bound binds) and a fast robot with a 2 N m torque limit (torque binds).

Then our robust (64-vertex) and jerk-bounded solve times at the same grids.

Run:  python benchmarks/bench_timing.py [--grids 250 500 1000 2000]
      (needs the ``bench`` extra for toppra)
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from wmr_opt.model.params import PlantBatch, RobotParams
from wmr_opt.planning.geometry import load_map
from wmr_opt.planning.pipeline import plan_path
from wmr_opt.planning.timing import optimal_trajectory, timing_plants
from wmr_opt.planning.topp import TimingLimits, grid_duration, solve_grid
from wmr_opt.planning.topp_model import path_geometry, torque_rows, wheel_speed_factor
from wmr_opt.trajectory import ArcLengthPath

MAP = "studies/maps/paper_map.toml"
LIMIT_SETS = {
    "default": TimingLimits(max_jerk_mps3=0.0),
    "torque 2 N m": TimingLimits(max_speed_mps=0.5, max_accel_mps2=1.0,
                                 max_lateral_accel_mps2=1.0, wheel_torque_limit_Nm=2.0,
                                 max_jerk_mps3=0.0),
}


def toppra_problem(path, limits: TimingLimits, plants: PlantBatch):
    """toppra's path and one canonical linear constraint with our coefficients."""
    import toppra
    import toppra.constraint as tc

    class Path(toppra.interpolator.AbstractGeometricPath):
        def __call__(self, ss, order=0):
            return path.evaluate(np.asarray(ss))[order]

        @property
        def dof(self):
            return 2

        @property
        def path_interval(self):
            return np.array([0.0, path.length_m])

    class Rows(tc.LinearConstraint):
        def __init__(self):
            super().__init__()
            self.discretization_type = tc.DiscretizationType.Interpolation

        def compute_constraint_params(self, _path, gridpoints, *args, **kwargs):
            geom = path_geometry(path, gridpoints)
            rows = torque_rows(plants, limits.usable_torque_Nm)
            ca, cb = rows.coefficients(geom)  # (G, 2, n)
            g_count = ca.shape[0]
            n = gridpoints.size
            a = np.concatenate([ca.reshape(2 * g_count, n).T, geom.sigma[:, None]], axis=1)
            b = np.concatenate([cb.reshape(2 * g_count, n).T, geom.dsigma[:, None]], axis=1)
            m = a.shape[1]
            c = np.zeros((n, m))
            eye = np.eye(m)
            F = np.repeat(np.concatenate([eye, -eye])[None], n, axis=0)
            hi = np.concatenate([rows.hi.ravel(), [limits.max_accel_mps2]])
            lo = np.concatenate([rows.lo.ravel(), [-limits.max_accel_mps2]])
            g = np.repeat(np.concatenate([hi, -lo])[None], n, axis=0)
            lat = np.abs(geom.sigma * geom.kappa)
            with np.errstate(divide="ignore"):
                lateral = np.where(lat > 0, limits.max_lateral_accel_mps2 / lat, np.inf)
            wheel = (limits.wheel_speed_limit_radps / wheel_speed_factor(geom, plants)) ** 2
            ub = np.minimum.reduce([(limits.max_speed_mps / geom.sigma) ** 2, lateral, wheel])
            xbound = np.stack([np.zeros(n), ub], axis=1)
            ubound = np.tile([-1e6, 1e6], (n, 1))
            # both ends of each interval, as ours (toppra's built-in constraints do this
            # conversion themselves; a custom one must)
            a, b, c, F, g, _, _ = tc.canlinear_colloc_to_interpolate(a, b, c, F, g, None,
                                                                     None, gridpoints)
            return a, b, c, F, g, ubound, xbound

    return Path(), Rows()


def run_toppra(path, limits, plants, grid_points):
    import toppra.algorithm as algo

    tpath, rows = toppra_problem(path, limits, plants)
    s = np.linspace(0.0, path.length_m, grid_points)
    t0 = time.perf_counter()
    inst = algo.TOPPRA([rows], tpath, gridpoints=s, solver_wrapper="seidel")
    _, sd, _ = inst.compute_parameterization(0.0, 0.0)
    wall = time.perf_counter() - t0
    if sd is None or np.any(~np.isfinite(sd)):
        return float("nan"), wall
    return grid_duration(s, np.asarray(sd) ** 2), wall


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--grids", type=int, nargs="+", default=[250, 500, 1000, 2000])
    args = parser.parse_args()
    path = plan_path(load_map(MAP)).smoothed.path
    s_curve = ArcLengthPath.through_waypoints(np.array([[0, 0], [0.4, 0.25], [0.8, -0.1],
                                                        [1.2, 0.2]]))
    print(f"paths: {MAP} smoothed, {path.length_m:.4f} m; S-curve {s_curve.length_m:.4f} m")
    nominal = PlantBatch.single(RobotParams())
    print("\n== same constraints (nominal plant, no jerk bound): grid optimum ==")
    print(f"{'path':>8} {'limits':>13} {'grid':>5} {'ours T [s]':>11} {'toppra T [s]':>12} "
          f"{'T ratio':>8} {'ours [s]':>9} {'toppra [s]':>10} {'time ratio':>10}")
    for label, p in (("paper", path), ("S-curve", s_curve)):
        for name, limits in LIMIT_SETS.items():
            for n in args.grids:
                t0 = time.perf_counter()
                ours = solve_grid(p, nominal, limits, n)
                ours_wall = time.perf_counter() - t0
                t_rival, rival_wall = run_toppra(p, limits, nominal, n)
                print(f"{label:>8} {name:>13} {n:>5} {ours.duration_s:>11.4f} "
                      f"{t_rival:>12.4f} {ours.duration_s / t_rival:>8.5f} {ours_wall:>9.3f} "
                      f"{rival_wall:>10.4f} {ours_wall / rival_wall:>10.1f}")
    print("\n== ours only: robust (64 vertices), jerk-bounded, full pipeline ==")
    print(f"{'case':>28} {'grid':>5} {'solve [s]':>9} {'wall [s]':>8} {'T grid [s]':>10} "
          f"{'T final [s]':>11} {'repairs':>7} {'scale':>7}")
    cases = {"robust, no jerk": (TimingLimits(max_jerk_mps3=0.0), timing_plants()),
             "robust, jerk 0.1 m/s^3": (TimingLimits(max_jerk_mps3=0.1), timing_plants()),
             "robust 2 N m, no jerk": (LIMIT_SETS["torque 2 N m"], timing_plants())}
    for name, (limits, plants) in cases.items():
        for n in args.grids:
            t0 = time.perf_counter()
            _, rep = optimal_trajectory(path, limits, plants, n)
            wall = time.perf_counter() - t0
            print(f"{name:>28} {n:>5} {rep.solve_s:>9.3f} {wall:>8.3f} "
                  f"{rep.grid_duration_s:>10.4f} {rep.duration_s:>11.4f} {rep.repairs:>7} "
                  f"{rep.time_scale:>7.4f}")


if __name__ == "__main__":
    main()
