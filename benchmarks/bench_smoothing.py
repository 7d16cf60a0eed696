"""Benchmark the smoothing per query, before and after, in one run (issue 14).

The queries are those of ``bench_planner.py``'s smoothing section: its seeded random
maps of 50 / 200 / 500 obstacles (its ``make_map``), the same random free points and
the same margin planners shared by all queries of a map. Each query is smoothed twice:
*cold* (the first time: every margin re-plan builds the graph it needs -- at
d9dcf29 the graph of the whole map at a new margin, once per map and margin; in this
tree the graph of the obstacles near the query, ``planning/cropped.py``) and *warm*
(the same call again: the re-plans find their graphs kept, and in this tree their
results; this is the smoother's own cost per query). Set-up per map, not
counted in any query, is printed on its own line: the free space, the base graph the
shortest polylines come from, and the (empty) margin planners.

The code *before* is exported from git (``--before-rev``, by default d9dcf29, the
main this work started from; 7781ca5 is where the smoothing speed-up began) and both
run in child processes, one after the other, on the same queries; every result is
compared (method, margin, length, the path sampled at 2000 stations): how many kept
their method and margin, the largest path change among those, how many changed at
all, and every result's verification (collision free, curvature within the bound).

``--blas-threads 1`` runs both sides with ``OPENBLAS_NUM_THREADS=1`` (and OMP): SLSQP's
small LAPACK calls are much slower with a thread pool on a loaded machine.

Run:  python benchmarks/bench_smoothing.py [--sizes 50 200 500] [--queries 100]
      [--before-rev REV] [--target-s 0.5] [--blas-threads N] [--keep DIR]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
BEFORE_REV = "d9dcf29"  # main when the crops of the margin re-plans started
POINTS = 200  # bench_planner draws 2 * max(queries, smooth-queries) = 200 points by default


def run_worker(sizes: list[int], queries: int, seed: int, rate: float, out: str) -> None:
    sys.path.insert(0, str(HERE))
    import shapely
    from bench_planner import DISK_SIDES, ROBOT_RADIUS_M, make_map

    from wmr_opt.planning.geometry import build_free_space
    from wmr_opt.planning.maps import random_free_points
    from wmr_opt.planning.pipeline import MarginPlanners
    from wmr_opt.planning.search import Planner
    from wmr_opt.planning.smoothing import smooth

    rows, setups = [], []
    for n in sizes:
        bounds, far, obstacles = make_map(n, seed + n)
        t0 = time.perf_counter()
        free = build_free_space(far, obstacles, ROBOT_RADIUS_M, DISK_SIDES)
        t1 = time.perf_counter()
        planner = Planner(free)
        t2 = time.perf_counter()
        rng = np.random.default_rng(seed + n)
        region = free.region
        shapely.prepare(region)
        pts = random_free_points(region, bounds, max(POINTS, 2 * queries), rng)
        t3 = time.perf_counter()
        margins = MarginPlanners(free, DISK_SIDES)
        setups.append({"n": n, "free_s": t1 - t0, "graph_s": t2 - t1,
                       "margins_s": time.perf_counter() - t3})
        for k in range(queries):
            s, g = tuple(pts[2 * k]), tuple(pts[2 * k + 1])
            shortest = planner.query(s, g)
            if shortest.length_m == 0:
                continue
            replan_s = [0.0]
            inner = margins.replanner(g)

            def replan(margin, start, inner=inner, acc=replan_s):
                t0 = time.perf_counter()
                try:
                    return inner(margin, start)
                finally:
                    acc[0] += time.perf_counter() - t0

            times, replans = [], []
            for _ in range(2):  # cold, then warm
                replan_s[0] = 0.0
                t0 = time.perf_counter()
                res = smooth(shortest.points, free, replan, max_curvature_rate_per_m2=rate)
                times.append(time.perf_counter() - t0)
                replans.append(replan_s[0])
            st = np.linspace(0.0, res.path.length_m, 2000)
            rows.append({"n": n, "k": k, "cold_s": times[0], "warm_s": times[1],
                         "replan_cold_s": replans[0], "replan_warm_s": replans[1],
                         "method": res.method, "margin": res.margin_m,
                         "length": res.check.length_m, "clearance": res.check.min_clearance_m,
                         "kappa": res.check.max_curvature_per_m,
                         "free": res.check.collision_free,
                         "samples": res.path.evaluate(st)[0].tolist()})
            print(f"  n={n} q{k}: {res.method} warm {times[1] * 1e3:.0f} ms", file=sys.stderr,
                  flush=True)
        # graphs of a whole map at a margin, built by the queries (the before side's
        # only kind; the crops' build one where a crop would hold most of the map)
        setups[-1]["whole_map_graphs"] = len(getattr(margins, "_planners", {}))
    Path(out).write_text(json.dumps({"rows": rows, "setups": setups}))


def export(rev: str, dest: Path) -> None:
    repo = subprocess.run(["git", "-C", str(HERE), "rev-parse", "--show-toplevel"],
                          check=True, capture_output=True, text=True).stdout.strip()
    tar = subprocess.run(["git", "-C", repo, "archive", rev, "wmr_opt"], check=True,
                         capture_output=True).stdout
    subprocess.run(["tar", "-x", "-C", str(dest)], input=tar, check=True)


def run_side(code_dir: Path, args, out: Path) -> list[dict]:
    env = dict(os.environ, PYTHONPATH=str(code_dir))
    if args.blas_threads:
        env.update(OPENBLAS_NUM_THREADS=str(args.blas_threads),
                   OMP_NUM_THREADS=str(args.blas_threads))
    cmd = [sys.executable, str(Path(__file__).resolve()), "--worker", str(out), "--sizes",
           *map(str, args.sizes), "--queries", str(args.queries), "--seed", str(args.seed),
           "--rate", str(args.rate)]
    subprocess.run(cmd, check=True, env=env, stderr=None if args.verbose else
                   subprocess.DEVNULL)
    return json.loads(out.read_text())


def changed(before: list[dict], after: list[dict]) -> tuple[int, int]:
    """Queries whose path changed at all, and those whose length changed by > 1e-9 m."""
    paths = lengths = 0
    for b, a in zip(before, after, strict=True):
        moved = (b["method"] != a["method"] or b["margin"] != a["margin"]
                 or not np.array_equal(np.array(b["samples"]), np.array(a["samples"])))
        paths += moved
        lengths += abs(b["length"] - a["length"]) > 1e-9
    return paths, lengths


def stats(values) -> str:
    v = np.asarray(values) * 1e3
    return (f"median {np.median(v):7.1f}  p95 {np.percentile(v, 95):7.1f}  "
            f"worst {v.max():8.1f} ms")


def compare(before: list[dict], after: list[dict]) -> tuple[int, int, float, float]:
    """Queries with the same method and margin, all queries, the largest path change
    among the former [m] and the largest length change over all [m]."""
    same_method = 0
    worst = 0.0
    worst_length = 0.0
    for b, a in zip(before, after, strict=True):
        worst_length = max(worst_length, abs(b["length"] - a["length"]))
        if b["method"] != a["method"] or b["margin"] != a["margin"]:
            continue
        same_method += 1
        dev = float(np.max(np.abs(np.array(b["samples"]) - np.array(a["samples"]))))
        worst = max(worst, dev, abs(b["length"] - a["length"]),
                    abs(b["clearance"] - a["clearance"]))
    return same_method, len(before), worst, worst_length


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[50, 200, 500])
    ap.add_argument("--queries", type=int, default=100)
    ap.add_argument("--seed", type=int, default=2024)
    ap.add_argument("--rate", type=float, default=100.0,
                    help="max_curvature_rate_per_m2 of the smoother (bench_planner's default)")
    ap.add_argument("--before-rev", default=BEFORE_REV)
    ap.add_argument("--target-s", type=float, default=0.5)
    ap.add_argument("--verbose", action="store_true")
    ap.add_argument("--blas-threads", type=int, default=0,
                    help="OPENBLAS_NUM_THREADS of both sides (0: as inherited)")
    ap.add_argument("--keep", help="directory to copy the per-query results (JSON) to")
    ap.add_argument("--worker", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.worker:
        run_worker(args.sizes, args.queries, args.seed, args.rate, args.worker)
        return
    with tempfile.TemporaryDirectory() as tmp:
        tmp_path = Path(tmp)
        (tmp_path / "before").mkdir()
        export(args.before_rev, tmp_path / "before")
        t0 = time.perf_counter()
        before_out = run_side(tmp_path / "before", args, tmp_path / "before.json")
        t1 = time.perf_counter()
        after_out = run_side(HERE.parent, args, tmp_path / "after.json")
        t2 = time.perf_counter()
        if args.keep:
            Path(args.keep).mkdir(parents=True, exist_ok=True)
            for name in ("before.json", "after.json"):
                (Path(args.keep) / name).write_text((tmp_path / name).read_text())
    print(f"smoothing per query, {args.queries} queries per map (bench_planner's maps and "
          f"points); before = {args.before_rev} ({t1 - t0:.0f} s), after = this tree "
          f"({t2 - t1:.0f} s); OPENBLAS_NUM_THREADS "
          f"{args.blas_threads or os.environ.get('OPENBLAS_NUM_THREADS', 'unset')}")
    before, after = before_out["rows"], after_out["rows"]
    for n in args.sizes:
        b = [r for r in before if r["n"] == n]
        a = [r for r in after if r["n"] == n]
        print(f"{n} obstacles, {len(a)} queries:")
        for name, out in (("before", before_out), ("after", after_out)):
            su = next(x for x in out["setups"] if x["n"] == n)
            print(f"  {name:6s} set-up of the map (not in any query): free space "
                  f"{su['free_s']:.2f} s, base graph {su['graph_s']:.2f} s, margin planners "
                  f"{su['margins_s'] * 1e3:.1f} ms; whole-map margin graphs the queries "
                  f"built: {su['whole_map_graphs']}")
        for name, rows in (("before", b), ("after", a)):
            warm = [r["warm_s"] for r in rows]
            cold = [r["cold_s"] for r in rows]
            own = [r["warm_s"] - r["replan_warm_s"] for r in rows]
            print(f"  {name:6s} warm {stats(warm)} | smoother alone (warm minus re-plans) "
                  f"worst {max(own) * 1e3:7.1f} ms | cold {stats(cold)}")
        same, total, dev, dlen = compare(b, a)
        moved, longer_or_shorter = changed(b, a)
        worst_after = max(r["warm_s"] for r in a)
        slow = [(r["k"], round(r["warm_s"], 2), r["method"]) for r in a
                if r["warm_s"] > args.target_s]
        print(f"  speed-up of the median {np.median([r['warm_s'] for r in b]) / np.median([r['warm_s'] for r in a]):.1f}x, "  # noqa: E501
              f"of the worst {max(r['warm_s'] for r in b) / worst_after:.1f}x; "
              f"same method and margin {same}/{total} (largest path, length or clearance "
              f"change among them {dev:.2e} m); largest length change {dlen:.2e} m; "
              f"paths changed {moved}/{total}, lengths changed {longer_or_shorter}/{total}")
        bad = [r["k"] for r in a if not r.get("free", True) and r["method"] != "polyline"]
        over = [r["k"] for r in a if r["kappa"] > 10.0 and r["method"] != "polyline"]
        methods = {m: sum(r["method"] == m for r in a) for m in sorted({r["method"] for r in a})}
        print(f"  after: verified collision-free {len(a) - len(bad)}/{len(a)}, curvature "
              f"over 10 1/m on {len(over)}; methods {methods}")
        print(f"  target worst warm <= {args.target_s:g} s: "
              f"{'met' if not slow else f'NOT met on {len(slow)} queries {slow}'}")
        cold_slow = [(r["k"], round(r["cold_s"], 2), r["method"]) for r in a
                     if r["cold_s"] > args.target_s]
        print(f"  target worst cold <= {args.target_s:g} s: "
              f"{'met' if not cold_slow else f'NOT met on {len(cold_slow)} queries {cold_slow}'}")
        for name, rows in (("before", b), ("after", a)):
            cold_build = max(r["replan_cold_s"] - r["replan_warm_s"] for r in rows)
            print(f"  {name:6s} cold extra: re-plans' first-use work (graphs built, results "
                  f"not yet kept), up to {cold_build:.2f} s in one query")


if __name__ == "__main__":
    main()
