"""Benchmark the planner against pyvisgraph 0.2.1 and extremitypathfinder 2.7.2.

Seeded random maps of 50 / 200 / 500 obstacles (half convex, half star-shaped), grown by
a robot of radius 0.05 m (8-sided circumscribed footprint, ~16 grown vertices per
obstacle). All three planners get the same grown polygons; the walls are moved far away
so they play no part. Rivals run in a child process under a time cap. Every rival path
is checked against ours (same length to 1e-6 relative) and against the free space.
Then the smoothing is measured on random queries: collision rate of the paper's plain
cubic spline vs the verified smoother, length ratio, curvature, and the curvature
continuity of the G2 repairs: largest |d kappa / ds| (bound ``--max-curvature-rate-per-m2``,
``inf`` for the former arc repairs with curvature steps) and curvature jump between
samples 0.5 mm apart, and the smoothing time.

The visibility build is measured before and after in the same run: today's NumPy build
(``method="pairs"``, the planner as it is without a C compiler) and the compiled grid
walk (``method="grid"``), with the edge sets and every query's length compared, next to
the rivals' builds; a table of all sizes and the target check at 500 obstacles
(graph build <= 1 s) close the run.

Run:  python benchmarks/bench_planner.py [--sizes 50 200 500 1000] [--queries 20]
      [--smooth-queries 100] [--cap-s 60] [--max-curvature-rate-per-m2 100]
      (needs the ``bench`` extra for the rivals)
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import statistics
import time
from unittest import mock

import numpy as np
import shapely
from shapely.geometry import LineString

from wmr_opt.planning import visibility
from wmr_opt.planning.geometry import build_free_space
from wmr_opt.planning.maps import random_free_points, random_obstacles
from wmr_opt.planning.pipeline import MarginPlanners
from wmr_opt.planning.search import Planner
from wmr_opt.planning.smoothing import check_path, cubic_spline, smooth

ROBOT_RADIUS_M = 0.05
DISK_SIDES = 8
FAR_M = 50.0  # walls this far outside the obstacle field
TARGET_N, TARGET_BUILD_S = 500, 1.0  # issue 14: graph build at 500 obstacles


def planner_before(free) -> Planner:
    """The planner as today's code builds it: no compiled kernel, the NumPy pairs build."""
    with mock.patch.object(visibility, "load_kernel", lambda: None):
        planner = Planner(free)
    assert planner.graph.method == "pairs"
    return planner


def make_map(n: int, seed: int):
    bounds, obstacles = random_obstacles(n, seed)
    far = (bounds[0] - FAR_M, bounds[1] - FAR_M, bounds[2] + FAR_M, bounds[3] + FAR_M)
    return bounds, far, obstacles


def _stub_tqdm() -> None:
    """pyvisgraph 0.2.1 imports tqdm without declaring it; it only draws progress bars."""
    try:
        import tqdm  # noqa: F401
    except ImportError:
        import sys
        import types

        stub = types.ModuleType("tqdm")
        stub.tqdm = lambda iterable, *args, **kwargs: iterable
        sys.modules["tqdm"] = stub


def rival_pyvisgraph(holes, queries, out):
    _stub_tqdm()  # in the rival's child process only
    import pyvisgraph as vg

    polys = [[vg.Point(float(x), float(y)) for x, y in h] for h in holes]
    t0 = time.perf_counter()
    graph = vg.VisGraph()
    graph.build(polys, workers=1, status=False)
    out.put(("build", time.perf_counter() - t0))
    for s, g in queries:
        t0 = time.perf_counter()
        try:
            path = graph.shortest_path(vg.Point(*s), vg.Point(*g))
            pts = [(p.x, p.y) for p in path]
        except Exception as err:  # noqa: BLE001 - report any rival failure
            pts = repr(err)
        out.put(("query", time.perf_counter() - t0, pts))
    out.put(("done",))


def rival_extremity(boundary, holes, queries, out):
    from extremitypathfinder import PolygonEnvironment

    t0 = time.perf_counter()
    env = PolygonEnvironment()
    env.store(boundary, holes, validate=False)
    out.put(("build", time.perf_counter() - t0))
    for s, g in queries:
        t0 = time.perf_counter()
        try:
            path, _length = env.find_shortest_path(s, g, verify=False)
            pts = [tuple(map(float, p)) for p in path]
        except Exception as err:  # noqa: BLE001 - report any rival failure
            pts = repr(err)
        out.put(("query", time.perf_counter() - t0, pts))
    out.put(("done",))


def _rival_child(target, args, out):
    """Run a rival in its child process; a crash is reported, not printed as a traceback."""
    try:
        target(*args, out)
    except Exception as err:  # noqa: BLE001 - report any rival failure
        out.put(("crash", f"{type(err).__name__}: {err}"))


def run_rival(target, args, cap_s):
    """``(build_s, answers, finished, crash)`` of a rival run under the time cap."""
    ctx = mp.get_context("fork")
    out = ctx.Queue()
    proc = ctx.Process(target=_rival_child, args=(target, args, out), daemon=True)
    proc.start()
    deadline = time.perf_counter() + cap_s
    build, queries, finished, crash = None, [], False, None
    while time.perf_counter() < deadline:
        try:
            msg = out.get(timeout=max(0.01, deadline - time.perf_counter()))
        except Exception:  # noqa: BLE001 - queue.Empty at the cap
            break
        if msg[0] == "build":
            build = msg[1]
        elif msg[0] == "query":
            queries.append((msg[1], msg[2]))
        elif msg[0] == "crash":
            crash = msg[1]
            break
        else:
            finished = True
            break
    if proc.is_alive():
        proc.terminate()
    proc.join(5)
    return build, queries, finished, crash


def length(points) -> float:
    p = np.asarray(points, dtype=float)
    return float(np.sum(np.hypot(*np.diff(p, axis=0).T))) if len(p) > 1 else 0.0


def compare(name, ours, rival, region, cap_s):
    build, answers, finished, crash = rival
    if build is None:
        print(f"  {name:22s} build " + (f"crashed ({crash[:70]})" if crash else
                                        f"did not finish within {cap_s:.0f} s"))
        return None
    same = bad_len = failed = invalid = 0
    times = []
    for (ql, _qpts), (t, pts) in zip(ours, answers, strict=False):
        times.append(t)
        if isinstance(pts, str) or len(pts) < 2:
            failed += 1
            continue
        if not all(region.covers(LineString([a, b])) for a, b in zip(pts[:-1], pts[1:],
                                                                     strict=True)):
            invalid += 1
        if abs(length(pts) - ql) <= 1e-6 * max(ql, 1e-12):
            same += 1
        else:
            bad_len += 1
    note = "" if finished else f" (cap {cap_s:.0f} s hit after {len(answers)} queries)"
    med = statistics.median(times) if times else float("nan")
    print(f"  {name:22s} build {build:9.3f} s  query median {med * 1e3:9.2f} ms  "
          f"same length {same}/{len(answers)}, different {bad_len}, through obstacles "
          f"{invalid}, failed {failed}{note}")
    return build, med


def print_table(rows) -> None:
    """The before/after table of the visibility build and the target check."""
    print("\nvisibility graph build, before (pairs, NumPy) and after (grid, compiled), one run:")
    print(f"  {'obstacles':>9s} {'grown v.':>8s} {'nodes':>6s} {'edges':>7s} {'before s':>9s} "
          f"{'after s':>8s} {'speed-up':>8s} {'same edges':>10s} {'same lengths':>12s} "
          f"{'pyvisgraph s':>12s} {'extremity s':>11s}")
    for r in rows:
        riv = [("cap" if v is None else f"{v:.3f}") if v != "-" else "-" for v in r["rivals"]]
        print(f"  {r['n']:9d} {r['grown']:8d} {r['nodes']:6d} {r['edges']:7d} "
              f"{r['before']:9.3f} {r['after']:8.3f} {r['before'] / r['after']:7.1f}x "
              f"{str(r['same_edges']):>10s} {r['same_len']:>12s} {riv[0]:>12s} {riv[1]:>11s}")
    hit = [r for r in rows if r["n"] == TARGET_N]
    if hit:
        r = hit[0]
        verdict = "MET" if r["after"] <= TARGET_BUILD_S and r["same_edges"] else "MISSED"
        print(f"  target at {TARGET_N} obstacles: graph build {r['after']:.3f} s <= "
              f"{TARGET_BUILD_S:g} s with the same edges: {verdict} (before {r['before']:.3f} s)")


def smoothing_stats(free, planner, pts, n_queries, rate=100.0):
    cubic_bad = 0
    rows = []
    margins = MarginPlanners(free, DISK_SIDES)  # crop graphs and re-plans shared by all queries
    for k in range(n_queries):
        s, g = tuple(pts[2 * k]), tuple(pts[2 * k + 1])
        shortest = planner.query(s, g)
        if shortest.length_m == 0:
            continue
        if not check_path(cubic_spline(shortest.points), free).collision_free:
            cubic_bad += 1
        t0 = time.perf_counter()
        out = smooth(shortest.points, free, margins.replanner(g),
                     max_curvature_rate_per_m2=rate)
        t_smooth = time.perf_counter() - t0
        # re-verified 4x more densely than the smoother's own check
        fine = check_path(out.path, free, check_spacing_m=0.0005)
        ratio = fine.length_m / shortest.length_m
        rows.append((fine.collision_free, ratio, fine.max_curvature_per_m, out.method,
                     t_smooth, fine.max_curvature_rate_per_m2, fine.max_curvature_jump_per_m))
        if ratio > 1.01 or not fine.collision_free or fine.max_curvature_per_m > 10:
            print(f"    query {k}: start {s}, goal {g}, polyline {shortest.length_m:.4f} m "
                  f"({len(shortest.points)} points), smoothed ratio {ratio:.5f}, |curvature| "
                  f"{fine.max_curvature_per_m:.3f} 1/m, free {fine.collision_free}, "
                  f"{out.method} (margin {out.margin_m:g} m)")
    free_ok = sum(r[0] for r in rows)
    ratios = np.array([r[1] for r in rows])
    curv = np.array([r[2] for r in rows])
    times = np.array([r[4] for r in rows])
    methods = {m: sum(r[3] == m for r in rows) for m in ("cubic", "circles", "fillet",
                                                         "polyline")}
    rates = np.array([r[5] for r in rows])
    jumps = np.array([r[6] for r in rows])
    repaired = np.array([r[3] != "cubic" for r in rows])
    print(f"  smoothing on {len(rows)} queries: plain cubic spline leaves free space on "
          f"{cubic_bad}/{len(rows)} ({100 * cubic_bad / max(1, len(rows)):.0f} %); verified "
          f"smoother leaves it on {len(rows) - free_ok}/{len(rows)} (checked every 0.5 mm)")
    print(f"    length ratio smoothed/polyline: median {np.median(ratios):.5f}, max "
          f"{ratios.max():.5f}, > 1.01 on {(ratios > 1.01).sum()}; |curvature| max median "
          f"{np.median(curv):.2f} 1/m, worst {curv.max():.3f} 1/m, > 10 on "
          f"{(curv > 10).sum()}; method {methods}; smoothing median "
          f"{np.median(times) * 1e3:.0f} ms, max {times.max() * 1e3:.0f} ms")
    rep_rates = rates[repaired] if repaired.any() else np.zeros(1)
    print(f"    G2 (rate bound {rate:g} 1/m^2): > 1 % longer on {(ratios > 1.01).mean():.1%}; "
          f"|dkappa/ds| worst {rates.max():.1f} 1/m^2 (repairs: median "
          f"{np.median(rep_rates):.1f}, worst {rep_rates.max():.1f}, over the bound on "
          f"{(rep_rates > rate).sum()}/{int(repaired.sum())}; cubic worst "
          f"{rates[~repaired].max(initial=0.0):.1f}); curvature jump per 0.5 mm worst "
          f"{jumps.max():.4f} 1/m")


def degenerate_cases(cap_s: float) -> None:
    """Small hand-made maps where the rivals are known to struggle; print what each returns."""
    from wmr_opt.errors import WmrOptError

    sq = np.array([[1.0, 1.0], [2.0, 1.0], [2.0, 2.0], [1.0, 2.0]])
    cases = [
        ("goal on an obstacle corner", [sq], (0.5, 0.5), (2.0, 2.0)),
        ("start on an obstacle edge", [sq], (1.5, 1.0), (1.5, 2.5)),
        ("obstacles sharing an edge", [sq, sq + [1.0, 0.0]], (1.5, 0.5), (1.5, 2.5)),
        ("start inside an obstacle", [sq], (1.5, 1.5), (2.8, 2.8)),
    ]
    bounds = (0.0, 0.0, 3.5, 3.0)
    print("degenerate cases (point robot, no growth): path length or error")
    for name, obstacles, start, goal in cases:
        try:
            free = build_free_space(bounds, obstacles, 0.0)
            ours = f"{Planner(free).query(start, goal).length_m:.6f} m"
        except WmrOptError as err:
            ours = f"{type(err).__name__}: {err}"
        holes = [np.asarray(o)[::-1] for o in obstacles]  # clockwise holes
        boundary = np.array([[0, 0], [3.5, 0], [3.5, 3.0], [0, 3.0]], float)
        res = []
        for rname, target, rargs in (
                ("pyvisgraph", rival_pyvisgraph, (holes, [(start, goal)])),
                ("extremitypathfinder", rival_extremity, (boundary, holes, [(start, goal)]))):
            build, answers, _done, crash = run_rival(target, rargs, cap_s)
            if crash is not None:
                res.append(f"{rname}: crashed ({crash[:60]})")
            elif build is None or not answers:
                res.append(f"{rname}: no answer")
            elif isinstance(answers[0][1], str):
                res.append(f"{rname}: error {answers[0][1][:60]}")
            else:
                pts = answers[0][1]
                ok = "" if len(pts) > 1 else " (empty path)"
                res.append(f"{rname}: {length(pts):.6f} m{ok}")
        print(f"  {name:28s} wmr_opt: {ours[:70]}")
        print(f"  {'':28s} " + "; ".join(res))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[50, 200, 500, 1000])
    ap.add_argument("--queries", type=int, default=20)
    ap.add_argument("--smooth-queries", type=int, default=100)
    ap.add_argument("--cap-s", type=float, default=60.0)
    ap.add_argument("--seed", type=int, default=2024)
    ap.add_argument("--no-rivals", action="store_true")
    ap.add_argument("--max-curvature-rate-per-m2", type=float, default=100.0,
                    help="bound on |dkappa/ds| of the repairs (inf: arcs, curvature steps)")
    args = ap.parse_args()
    if not args.no_rivals:
        degenerate_cases(min(args.cap_s, 30.0))
    targets = {50: (0.090, 0.002), 200: (0.85, 0.007), 500: (TARGET_BUILD_S, 0.020)}
    rows = []
    for n in args.sizes:
        bounds, far, obstacles = make_map(n, args.seed + n)
        t0 = time.perf_counter()
        free = build_free_space(far, obstacles, ROBOT_RADIUS_M, DISK_SIDES)
        t_grow = time.perf_counter() - t0
        _ = free.region  # shared by both builds: not part of either's time
        before = planner_before(free)
        t0 = time.perf_counter()
        planner = Planner(free)
        t_build = t_grow + time.perf_counter() - t0
        g, g0 = planner.graph, before.graph
        same_edges = bool(np.array_equal(g.edge_i, g0.edge_i)
                          and np.array_equal(g.edge_j, g0.edge_j))
        rng = np.random.default_rng(args.seed + n)
        region = free.region
        shapely.prepare(region)
        pts = random_free_points(region, bounds, 2 * max(args.queries, args.smooth_queries), rng)
        queries = [(tuple(pts[2 * k]), tuple(pts[2 * k + 1])) for k in range(args.queries)]
        ours, qtimes, same_len = [], [], 0
        for s, goal in queries:
            res = planner.query(s, goal)
            ours.append((res.length_m, res.points))
            qtimes.append(res.query_s)
            same_len += before.query(s, goal).length_m == res.length_m
        tb, tq = targets.get(n, (float("nan"), float("nan")))
        print(f"{n} obstacles: {len(g.boundary.edge_start)} grown vertices, {g.n_nodes} "
              f"reflex, {g.n_edges} edges")
        print(f"  {'wmr_opt before (pairs)':22s} graph {g0.build_s:9.3f} s, {g0.n_edges} edges")
        print(f"  {'wmr_opt (' + g.method + ')':22s} build {t_build:9.3f} s (growth "
              f"{t_grow:.3f} s, graph {g.build_s:.3f} s; graph target {tb} s)  query median "
              f"{statistics.median(qtimes) * 1e3:7.2f} ms, max {max(qtimes) * 1e3:.2f} ms "
              f"(target {tq * 1e3:.0f} ms); same edges as before: {same_edges}, same "
              f"lengths {same_len}/{len(queries)}")
        row = {"n": n, "grown": len(g.boundary.edge_start), "nodes": g.n_nodes,
               "edges": g.n_edges, "before": g0.build_s, "after": g.build_s,
               "same_edges": same_edges, "same_len": f"{same_len}/{len(queries)}",
               "rivals": ["-", "-"]}
        if not args.no_rivals:
            comp = free.components[0]
            holes = [np.asarray(r.coords)[:-1] for r in comp.interiors]
            boundary = np.asarray(comp.exterior.coords)[:-1]
            for k, (name, target, rargs) in enumerate((
                    ("pyvisgraph 0.2.1", rival_pyvisgraph, (holes, queries)),
                    ("extremitypathfinder", rival_extremity, (boundary, holes, queries)))):
                res = compare(name, ours, run_rival(target, rargs, args.cap_s), region,
                              args.cap_s)
                row["rivals"][k] = None if res is None else res[0]
                if res is not None:
                    print(f"  {'':22s} ratio rival/ours: build {res[0] / t_build:8.1f}x, "
                          f"query {res[1] / statistics.median(qtimes):8.1f}x")
        rows.append(row)
        if args.smooth_queries:
            smoothing_stats(free, planner, pts, args.smooth_queries,
                            args.max_curvature_rate_per_m2)
    print_table(rows)


if __name__ == "__main__":
    main()
