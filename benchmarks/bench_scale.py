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
import resource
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
    el = float("inf")
    for _ in range(int(sys.argv[4])):  # best of the repeats: a short run is noisy
        t = time.perf_counter()
        res = simulate_batch(sc.reference, inputs, sc.settings())
        el = min(el, time.perf_counter() - t)
    print(json.dumps({"seconds": el, "ms_per_sample": 1e3 * el / n,
                      "maxrss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}))
""")


_KERNEL = textwrap.dedent("""
    import json, sys, time
    import numpy as np
    from pathlib import Path
    from wmr_opt.study import stages
    from wmr_opt.study.evaluate import controller_vector, draw_samples, simulate
    from wmr_opt.study.spec import load_spec
    spec = load_spec(Path(sys.argv[1]))
    n, reps = int(sys.argv[2]), int(sys.argv[3])
    sc = stages.point_scenario(spec.scenario, None)
    kp = stages.kind_params_for_stage(spec, "mc")
    plants, amp = draw_samples(sc, n, 7, kp["sinusoid_amplitude_Nm"])
    cpar = np.tile(controller_vector(sc, None), (n, 1))
    run = lambda: simulate(sc, plants, cpar, amplitude_Nm=amp,
                           frequency_hz=kp["sinusoid_frequency_hz"])
    run()  # compile / load the kernel
    best = float("inf")
    for _ in range(reps):  # one thread, as in a study's worker: its core time
        t = time.process_time()
        run()
        best = min(best, time.process_time() - t)
    print(json.dumps({"ms_per_sample": 1e3 * best / n}))
""")


def _run(tree: Path, code: str, *args: str) -> dict:
    env = dict(os.environ, PYTHONPATH=str(tree))
    # cwd = the tree: ``python -c`` puts the working directory first on sys.path
    out = subprocess.run([sys.executable, "-c", code, *args], env=env, capture_output=True,
                         text=True, check=True, cwd=str(tree))
    return json.loads(out.stdout.strip().splitlines()[-1])


def _study_seconds(tree: Path, spec: Path, out: Path, workers: int) -> tuple[float, float]:
    """Wall time [s] of ``wmr-opt study run`` and the core time of all its processes [s]."""
    env = dict(os.environ, PYTHONPATH=str(tree))
    code = ("import sys, time; from wmr_opt.cli import main; t = time.perf_counter()\n"
            "try:\n    main()\nexcept SystemExit:\n    pass\n"
            "print('SECONDS', time.perf_counter() - t)")
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    done = subprocess.run([sys.executable, "-c", code, "study", "run", str(spec), "--out",
                           str(out), "--fresh", "--quiet", "--no-report", "--workers",
                           str(workers)], env=env, capture_output=True, text=True,
                          cwd=str(tree))
    after = resource.getrusage(resource.RUSAGE_CHILDREN)  # the workers too (reaped by it)
    lines = [ln for ln in done.stdout.splitlines() if ln.startswith("SECONDS")]
    if not lines:
        raise RuntimeError(done.stdout + done.stderr)
    core = (after.ru_utime + after.ru_stime) - (before.ru_utime + before.ru_stime)
    return float(lines[-1].split()[1]), core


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


def _repeats(n: int) -> int:
    """Runs of ``simulate`` at N samples whose best is reported: about 16 k samples' worth."""
    return max(1, min(5, 16000 // n))


def _simulate_rows(trees: list[tuple[str, Path]], full: bool) -> None:
    """The simulator's cost per sample as N grows, per tree."""
    sizes = [1000, 4000, 16000, 100000] + ([1000000] if full else [])
    duration = 20.0 if full else 4.0
    scenario = str(ROOT / "studies" / "paper.toml")
    print(f"\nsimulate, [samples] count = N, {duration:g} s at 1 kHz: ms per sample "
          f"(peak memory)")
    for n in sizes:
        cells = []
        for label, tree in trees:
            r = _run(tree, _SIMULATE, str(n), str(duration), scenario, str(_repeats(n)))
            cells.append(f"{label} {r['ms_per_sample']:.3f} ms ({r['maxrss_mb']:.0f} MB)")
        print(f"  N = {n:>7}: " + " | ".join(cells), flush=True)
    print("  (wall time per sample of one simulate_batch call on all cores, the best of "
          + ", ".join(f"{_repeats(n)} at {n}" for n in sizes) + " runs; at 1 M samples use "
          "--full)")


def _mc_cell(label: str, tree: Path, spec_small: Path, spec: Path, sizes: tuple[int, int],
             out: Path, workers: int) -> str:
    """One tree's Monte Carlo row: wall time, its extrapolation, core time per sample.

    The study runs at two sizes; the difference gives the marginal cost per sample (what
    300 k and 1 M samples add), the rest is fixed (start-up, the vertices stage, ...).
    """
    kernel = _run(tree, _KERNEL, str(spec), "1024", "3")["ms_per_sample"]
    wall_small, core_small = _study_seconds(tree, spec_small, out, workers)
    wall, core = _study_seconds(tree, spec, out, workers)
    dn = sizes[1] - sizes[0]
    wall_per, core_per = (wall - wall_small) / dn, 1e3 * (core - core_small) / dn
    fixed = wall - sizes[1] * wall_per
    return (f"{label} {wall:.1f} s -> 300 k {(fixed + 3e5 * wall_per) / 60:.2f} min, "
            f"1 M {(fixed + 1e6 * wall_per) / 60:.2f} min; core/sample {core_per:.3f} = "
            f"kernel {kernel:.3f} + rest {core_per - kernel:.3f} ms, fixed "
            f"{core - 1e-3 * core_per * sizes[1]:.1f} core-s")


def _mc_rows(trees: list[tuple[str, Path]], mc: int, workers: int) -> None:
    """The Monte Carlo studies: wall time and core time per sample, per tree."""
    tmp = Path(os.environ.get("TMPDIR", "/tmp")) / "wmr_bench_scale"
    tmp.mkdir(parents=True, exist_ok=True)
    sizes = (max(1024, mc // 4), mc)
    print(f"\nMonte Carlo study, {sizes[0]} and {mc} samples x 20 s, {workers} workers: "
          f"wall time at {mc}, extrapolated with the marginal cost per sample; core time "
          "per sample (all processes) = kernel (one thread, best of 3) + the rest")
    for camera in (False, True):
        cells = []
        for label, tree in trees:
            try:
                cells.append(_mc_cell(label, tree, _mc_spec(tmp, sizes[0], camera),
                                      _mc_spec(tmp, mc, camera), sizes, tmp / f"out_{label}",
                                      workers))
            except (RuntimeError, subprocess.CalledProcessError) as err:
                text = str(err).strip().splitlines()[-1][:60] if str(err).strip() else "failed"
                cells.append(f"{label} n/a ({text})")
        print(f"  {'camera loop, EKF + predict' if camera else 'ideal loop'}:\n    "
              + "\n    ".join(cells), flush=True)
    print(f"  (load average now {os.getloadavg()[0]:.2f})")


def main() -> None:
    """Print the table's rows, before and after."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--before", type=Path, help="checkout of the code before the change")
    ap.add_argument("--full", action="store_true",
                    help="the issue's sizes: up to 1 M samples and 100 k-sample studies")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--skip-planner", action="store_true")
    ap.add_argument("--mc-only", action="store_true",
                    help="only the Monte Carlo rows (no simulate sizes, no planner)")
    ap.add_argument("--mc-samples", type=int, help="samples of the Monte Carlo rows")
    args = ap.parse_args()
    trees = ([("before", args.before.resolve())] if args.before else []) + [("after", ROOT)]
    print(f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores")
    if not args.mc_only:
        _simulate_rows(trees, args.full)
    _mc_rows(trees, args.mc_samples or (100000 if args.full else 10000), args.workers)
    if not (args.skip_planner or args.mc_only):
        for script in ("bench_planner.py", "bench_smoothing.py"):
            if (HERE / script).exists():
                print(f"\n{script}:", flush=True)
                subprocess.run([sys.executable, str(HERE / script)], cwd=str(ROOT),
                               env=dict(os.environ, PYTHONPATH=str(ROOT)))


if __name__ == "__main__":
    main()
