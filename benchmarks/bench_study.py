"""Benchmark of the study runner (issue 5).

A sweep of 1000 gain points (10 gamma x 10 rho x 10 eta) x 64 vertices x 20 s at 1 kHz:
64 000 closed-loop simulations. Prints simulations per second and the overhead of the
store and the scheduler as a fraction of the simulation time, for the local process pool
and for a local Dask cluster. The simulation time is measured in the same run by
simulating the same 64 000 samples directly (no store, no scheduler), on all cores.

Run: ``python benchmarks/bench_study.py [--points 1000] [--workers 2] [--skip-dask]``.
Target: the whole sweep in under 2 minutes on a 2-core machine, overhead < 5 %.
"""

from __future__ import annotations

import argparse
import math
import os
import tempfile
import time
from pathlib import Path

import numpy as np

from wmr_opt.model.params import PlantBatch
from wmr_opt.sim.batch import BatchInputs, simulate_batch
from wmr_opt.study.evaluate import controller_vector
from wmr_opt.study.runner import run_study
from wmr_opt.study.spec import spec_from_dict

STUDIES = Path(__file__).resolve().parents[1] / "studies"


def make_spec(points: int) -> object:
    side = max(1, round(points ** (1 / 3)))
    grid = {"gamma": list(np.linspace(2.0, 8.0, side)),
            "rho": list(np.linspace(4.0, 12.0, side)),
            "eta": list(np.linspace(1.5, 7.5, side))}
    return spec_from_dict({"study": {"kind": "sweep", "scenario": str(STUDIES / "paper.toml"),
                                     "name": "bench_sweep"},
                           "sweep": grid,
                           "criteria": {"max_error_m": 0.001, "peak_wheel_torque_Nm": 20.0}})


def direct_simulation_time(spec: object, workers: int) -> tuple[float, int]:
    """Simulate every (gain point, vertex) sample directly, batched, on ``workers`` threads."""
    scenario = spec.build_scenario()
    from wmr_opt.study.sweep import grid_points

    gains = grid_points(spec.params)
    vert = scenario.uncertainty.vertices(scenario.nominal)
    nv = len(vert)
    cpar = np.vstack([np.tile(controller_vector(scenario, g), (nv, 1)) for g in gains])
    plants = PlantBatch(np.vstack([vert.params] * len(gains)),
                        np.vstack([vert.disturbance_Nm] * len(gains)))
    t0 = time.perf_counter()
    res = simulate_batch(scenario.reference, BatchInputs(plants, cpar, scenario.initial_state),
                         scenario.settings(), threads=workers)
    return time.perf_counter() - t0, res.n_samples


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--points", type=int, default=1000)
    ap.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    ap.add_argument("--skip-dask", action="store_true")
    args = ap.parse_args()
    spec = make_spec(args.points)
    n_points = math.prod(len(spec.params[k]) for k in ("gamma", "rho", "eta",
                                                       "boundary_layer",
                                                       "wheel_torque_limit_Nm"))
    sims = n_points * 64
    print(f"sweep: {n_points} gain points x 64 vertices = {sims} simulations of 20 s at "
          f"1 kHz, {args.workers} workers")
    t_sim, n = direct_simulation_time(spec, args.workers)
    print(f"direct batch simulation (no store, no scheduler): {t_sim:.1f} s, "
          f"{n / t_sim:.0f} simulations/s")
    def report(name: str, wall: float, extra: str = "") -> None:
        overhead = (wall - t_sim) / t_sim
        print(f"{name}: {wall:.1f} s for the whole study ({sims / wall:.0f} simulations/s; "
              f"target < 120 s); overhead of the store and the scheduler vs the direct "
              f"simulation: {100 * overhead:.1f} % (target < 5 %){extra}")

    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        out = run_study(spec, tmp, show_progress=False, workers=args.workers)
        assert out.complete, out
        report("local pool", time.perf_counter() - t0, " (includes starting the workers)")
    if args.skip_dask:
        return
    from distributed import LocalCluster

    t0 = time.perf_counter()
    with LocalCluster(n_workers=args.workers, threads_per_worker=1, processes=True,
                      host="127.0.0.1", dashboard_address=None) as cluster:
        t_start = time.perf_counter() - t0
        with tempfile.TemporaryDirectory() as tmp:
            t0 = time.perf_counter()
            out = run_study(spec, tmp, show_progress=False,
                            scheduler=cluster.scheduler_address)
            assert out.complete, out
            wall = time.perf_counter() - t0
    report("local Dask cluster (running)", wall)
    report("local Dask cluster (started for the study)", wall + t_start,
           f" (of which {t_start:.1f} s starting the cluster)")

if __name__ == "__main__":
    main()
