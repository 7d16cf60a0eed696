"""Issue 14's table, before and after, in one run: simulator cost per sample as N grows, a
Monte Carlo study in the ideal loop and in the camera loop, the visibility graph and the
smoothing at 500 obstacles.

"Before" is another checkout of the package (``--before PATH``, e.g. a git worktree of the
commit before the change: ``git worktree add /tmp/before <commit>``); each measurement runs
in a fresh process with that tree first on ``PYTHONPATH``, then with this one. Without
``--before`` only "after" is measured.

    python benchmarks/bench_scale.py --before /tmp/before            # minutes
    python benchmarks/bench_scale.py --before /tmp/before --full     # the issue's sizes

The planner rows run ``bench_planner.py`` and ``bench_smoothing.py``, which time today's and
the earlier algorithms side by side themselves.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent

_SIMULATE = textwrap.dedent("""
    import dataclasses, json, resource, sys, time
    from wmr_opt.sim.batch import BatchInputs, simulate_batch
    from wmr_opt.sim.scenario import load_scenario
    n, duration = int(sys.argv[1]), float(sys.argv[2])
    sc = load_scenario(sys.argv[3])
    sc = dataclasses.replace(
        sc, samples=dataclasses.replace(sc.samples, count=n),
        simulation=dataclasses.replace(sc.simulation, duration_s=duration,
                                       rms_after_s=min(5.0, duration / 2)))
    inputs = BatchInputs(sc.plants(), sc.controller_parameters(), sc.initial_state)
    warm = dataclasses.replace(inputs, plants=type(inputs.plants)(
        inputs.plants.params[:64], inputs.plants.disturbance_Nm[:64]))
    simulate_batch(sc.reference, warm, sc.settings())  # compile / load the kernel
    t = time.perf_counter()
    res = simulate_batch(sc.reference, inputs, sc.settings())
    el = time.perf_counter() - t
    print(json.dumps({"seconds": el, "ms_per_sample": 1e3 * el / n,
                      "maxrss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}))
""")


def _run(tree: Path, code: str, *args: str) -> dict:
    env = dict(os.environ, PYTHONPATH=str(tree))
    # cwd = the tree: ``python -c`` puts the working directory first on sys.path
    out = subprocess.run([sys.executable, "-c", code, *args], env=env, capture_output=True,
                         text=True, check=True, cwd=str(tree))
    return json.loads(out.stdout.strip().splitlines()[-1])


def _study_seconds(tree: Path, spec: Path, out: Path, workers: int) -> float:
    env = dict(os.environ, PYTHONPATH=str(tree))
    code = ("import sys, time; from wmr_opt.cli import main; t = time.perf_counter()\n"
            "try:\n    main()\nexcept SystemExit:\n    pass\n"
            "print('SECONDS', time.perf_counter() - t)")
    done = subprocess.run([sys.executable, "-c", code, "study", "run", str(spec), "--out",
                           str(out), "--fresh", "--quiet", "--no-report", "--workers",
                           str(workers)], env=env, capture_output=True, text=True,
                          cwd=str(tree))
    lines = [ln for ln in done.stdout.splitlines() if ln.startswith("SECONDS")]
    if not lines:
        raise RuntimeError(done.stdout + done.stderr)
    return float(lines[-1].split()[1])


def _mc_spec(folder: Path, samples: int, camera: bool) -> Path:
    camera_tables = textwrap.dedent("""
        [scenario.controller]
        boundary_layer = [0.02, 0.05]
        wheel_torque_limit_Nm = 20.0

        [scenario.measurement]
        camera_rate_hz = 30.0
        latency_s = 0.06
        position_noise_mm = 1.45
        heading_noise_deg = 1.0
        encoder_counts_per_rev = 2000

        [scenario.estimator]
        kind = "ekf"
        predict = true
    """) if camera else ""
    text = textwrap.dedent(f"""
        [study]
        kind = "montecarlo"
        scenario = "{ROOT / 'studies' / 'paper.toml'}"
        {camera_tables}
        [montecarlo]
        samples = {samples}
        batch = 1024

        [criteria]
        max_error_m = 0.01
    """)
    path = folder / f"mc_{'camera' if camera else 'ideal'}_{samples}.toml"
    path.write_text(text)
    return path


def main() -> None:
    """Print the table's rows, before and after."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--before", type=Path, help="checkout of the code before the change")
    ap.add_argument("--full", action="store_true",
                    help="the issue's sizes: up to 1 M samples and 100 k-sample studies")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--skip-planner", action="store_true")
    args = ap.parse_args()
    trees = ([("before", args.before.resolve())] if args.before else []) + [("after", ROOT)]
    print(f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores")
    sizes = [1000, 4000, 16000, 100000] + ([1000000] if args.full else [])
    duration = 20.0 if args.full else 4.0
    scenario = str(ROOT / "studies" / "paper.toml")
    print(f"\nsimulate, [samples] count = N, {duration:g} s at 1 kHz: ms per sample "
          f"(peak memory)")
    for n in sizes:
        cells = []
        for label, tree in trees:
            r = _run(tree, _SIMULATE, str(n), str(duration), scenario)
            cells.append(f"{label} {r['ms_per_sample']:.3f} ms ({r['maxrss_mb']:.0f} MB)")
        print(f"  N = {n:>7}: " + " | ".join(cells), flush=True)
    print("  (per sample, incl. a fixed ~0.1 s of set-up; at 1 M samples use --full)")
    mc = 100000 if args.full else 10000
    tmp = Path(os.environ.get("TMPDIR", "/tmp")) / "wmr_bench_scale"
    tmp.mkdir(parents=True, exist_ok=True)
    print(f"\nMonte Carlo study, {mc} samples x 20 s, {args.workers} workers: wall time")
    for camera in (False, True):
        spec = _mc_spec(tmp, mc, camera)
        cells = []
        for label, tree in trees:
            try:
                sec = _study_seconds(tree, spec, tmp / f"out_{label}", args.workers)
                cells.append(f"{label} {sec:.1f} s ({sec * 300000 / mc / 60:.1f} min for "
                             f"300 k)")
            except RuntimeError as err:  # e.g. no camera loop in the earlier code
                cells.append(f"{label} n/a ({str(err).strip().splitlines()[-1][:60]})")
        print(f"  {'camera loop, EKF + predict' if camera else 'ideal loop':<27}: "
              + " | ".join(cells), flush=True)
    if not args.skip_planner:
        for script in ("bench_planner.py", "bench_smoothing.py"):
            if (HERE / script).exists():
                print(f"\n{script}:", flush=True)
                subprocess.run([sys.executable, str(HERE / script)], cwd=str(ROOT),
                               env=dict(os.environ, PYTHONPATH=str(ROOT)))


if __name__ == "__main__":
    main()
