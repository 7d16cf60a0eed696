"""Benchmark of the batch simulator (issues 2 and 9).

1000 samples x 20 s at 1 kHz (20 000 steps), sign() switching, the paper's gains, plant
parameters drawn from the +-20 % box. Prints wmr_opt's compiled kernel at 1 thread and at
all threads, and, measured in the same run, the ratio against single-threaded rivals at
equal threads (wmr_opt at 1 thread):

* a plain NumPy-vectorised implementation of the same loop, written here by hand from
  docs/equations.md (the usual way to write it in Python), run in full;
* ``scipy.integrate.solve_ivp`` as a careful user would write it: per sample, the
  zero-order-hold law evaluated at every control instant and the torque held over the
  period, each period integrated by RK45 (rtol 1e-6) with a plain NumPy right-hand side
  of the reduced v-omega plant (docs/equations.md section 1a), the solver state carried
  from period to period; at least 20 samples x the full 20 s are measured and the time is
  scaled to N linearly in samples; its RMS errors are checked against wmr_opt's;
* wmr_opt's own pure NumPy path (used where no C compiler exists), extrapolated.

Also the peak resident memory of a child process that runs N = 10 000 (target < 2 GiB).

The camera loop (issue 12): the same N samples x 20 s seen through a 30 Hz camera with
40 ms latency (1 mm / 0.5 deg noise, 5 % frames lost, 2000-count encoders) by the EKF with
``predict = true`` (target <= 3 s at all threads on the 2-core machine), its ratio to the
ideal loop on the same samples and threads, and a small table of the other estimators. Both
loops use the boundary layer Phi = (0.1, 0.3) there: with sign() switching the delayed loop
loses the robot, and a diverged sample stops early (it would flatter the time).

Run: ``python benchmarks/bench_sim.py [--samples 1000] [--quick] [--camera-only]``.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import os
import resource
import subprocess
import sys
import time
from dataclasses import dataclass

import numpy as np
from scipy.integrate import solve_ivp

from wmr_opt.control.estimator import EstimatorConfig
from wmr_opt.control.smc import SMCConfig
from wmr_opt.model.params import PlantBatch, RobotParams, UncertaintyBox, b1_of, b2_of
from wmr_opt.sim import kernel
from wmr_opt.sim.batch import BatchInputs, BatchResult, RunSettings, reference_table, simulate_batch
from wmr_opt.sim.camera import CameraLoop
from wmr_opt.sim.measurement import MeasurementModel, NoiseGrid
from wmr_opt.trajectory import CircleTrajectory

RP, BOX = RobotParams(), UncertaintyBox()
Q0 = np.array([0.28, 0.395, math.radians(5.0), 0.0, 0.0])
TRAJ = CircleTrajectory((0.3, 0.9), 0.5, 0.1, -math.pi / 2, 20.0)
DT = 1e-3
STEPS = 20000
RMS_AFTER_S = 5.0
IVP_RTOL, IVP_ATOL = 1e-6, 1e-9
#: The camera-loop row's measurement model (issue 12) and its boundary layer [m/s, rad/s].
CAMERA = MeasurementModel(camera_rate_hz=30.0, latency_s=0.04, position_noise_mm=1.0,
                          heading_noise_deg=0.5, frame_drop_probability=0.05,
                          encoder_counts_per_rev=2000, seed=1)
CAMERA_PHI = (0.1, 0.3)
#: The estimator variants of the table: (kind, predict).
VARIANTS = (("ideal", False), ("ideal", True), ("differentiate", False),
            ("differentiate", True), ("ekf", False), ("ekf", True))


def numpy_rival(params: np.ndarray, dist: np.ndarray, steps: int) -> np.ndarray:
    """The same closed loop, hand-written with NumPy arrays over the batch.

    Returns the RMS position error after 5 s per sample (NaN when steps <= 5000).
    """
    n = params.shape[0]
    m, inertia, r, b, iw = params.T
    b1 = 1.0 / (r * (m + 2 * iw / r**2))
    b2 = b * r / (inertia * r**2 + 2 * iw * b**2)
    beta_hat, beta_max = BOX.controller_bounds(RP)
    g1 = g2 = 5.0
    rho, eta1, eta2, d1m, d2m = 7.5, 7.5, 7.5, 0.5, 0.5
    x, y, phi = np.full(n, Q0[0]), np.full(n, Q0[1]), np.full(n, Q0[2])
    v, w = np.zeros(n), np.zeros(n)
    t_all = np.arange(steps) * DT
    ref = TRAJ.evaluate(t_all)
    sq, cnt = np.zeros(n), 0
    for k in range(steps):
        xr, xr1, xr2, xr3 = ref.x[:, k]
        yr, yr1, yr2, yr3 = ref.y[:, k]
        c, s = np.cos(phi), np.sin(phi)
        xd, yd = v * c, v * s
        e1, e2 = x - xr, y - yr
        if k * DT >= 5.0:
            sq += e1 * e1 + e2 * e2
            cnt += 1
        p1, p2 = xr1 - g1 * e1, yr1 - g2 * e2
        p1d, p2d = xr2 - g1 * (xd - xr1), yr2 - g2 * (yd - yr1)
        pn2 = p1 * p1 + p2 * p2
        pn = np.sqrt(pn2)
        fp = (p1 * p1d + p2 * p2d) / pn
        s1 = v - pn
        u1 = beta_hat[0] * fp - eta1 * (d1m + beta_max[0] * np.abs(fp)) * np.sign(s1)
        vd = u1 / beta_hat[0]
        xdd = vd * c - v * w * s
        ydd = vd * s + v * w * c
        p1dd, p2dd = xr3 - g1 * (xdd - xr2), yr3 - g2 * (ydd - yr2)
        psi = np.arctan2(p2, p1)
        psid = (p1 * p2d - p2 * p1d) / pn2
        psidd = (p1 * p2dd - p2 * p1dd) / pn2 - 2 * psid * (p1 * p1d + p2 * p2d) / pn2
        M = np.remainder(psi - phi + np.pi, 2 * np.pi) - np.pi
        s2 = (psid - w) + rho * M
        h = psidd + rho * (psid - w)
        u2 = beta_hat[1] * h + eta2 * (d2m + beta_max[1] * np.abs(h)) * np.sign(s2)
        a1, a2 = b1 * (u1 + dist[:, 0]), b2 * (u2 + dist[:, 1])

        def f(ph: np.ndarray, vv: np.ndarray, ww: np.ndarray) -> tuple:
            return vv * np.cos(ph), vv * np.sin(ph), ww

        k1 = f(phi, v, w)
        k2 = f(phi + 0.5 * DT * k1[2], v + 0.5 * DT * a1, w + 0.5 * DT * a2)
        k3 = f(phi + 0.5 * DT * k2[2], v + 0.5 * DT * a1, w + 0.5 * DT * a2)
        k4 = f(phi + DT * k3[2], v + DT * a1, w + DT * a2)
        x = x + DT / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
        y = y + DT / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
        phi = phi + DT / 6 * (k1[2] + 2 * k2[2] + 2 * k3[2] + k4[2])
        v = v + DT * a1
        w = w + DT * a2
    return np.sqrt(sq / cnt) if cnt else np.full(n, np.nan)


def held_input_rhs(_t: float, z: np.ndarray, a1: float, a2: float) -> np.ndarray:
    """Reduced v-omega plant (docs/equations.md 1a) with ``a = [b1 (u1+d1), b2 (u2+d2)]`` held."""
    return np.array([z[3] * math.cos(z[2]), z[3] * math.sin(z[2]), z[4], a1, a2])


@dataclass(frozen=True)
class IvpRun:
    """The solve_ivp rival on k samples: time [s], RMS error [m] and final state per sample."""

    elapsed_s: np.ndarray
    rms_error_m: np.ndarray
    final_state: np.ndarray
    rhs_calls: int


def solve_ivp_rival(plants: PlantBatch, cp: np.ndarray, n_periods: int) -> IvpRun:
    """One sample at a time: ZOH law at each control instant, RK45 over each period.

    The law is wmr_opt's generated NumPy law (the same formulas as the C kernel, as
    ``wmr_opt.sim.batch._run_numpy`` calls it); the reference is tabulated beforehand, as
    wmr_opt does outside its timed region. The RMS error is taken at the control instants
    from ``RMS_AFTER_S`` on, as wmr_opt's ``rms_error_m``.
    """
    law, _ = kernel.numpy_functions("nominal")
    table = reference_table(TRAJ, np.arange(n_periods) * DT)[0].tolist()
    cpl = [float(c) for c in cp]
    k_samples = len(plants)
    elapsed, rms, final, calls = np.empty(k_samples), np.empty(k_samples), [], 0
    for i in range(k_samples):
        start = time.perf_counter()
        pl, d = plants.params[i].tolist(), plants.disturbance_Nm[i].tolist()
        b1, b2 = b1_of(*pl), b2_of(*pl)
        q, sq, cnt = Q0.copy(), 0.0, 0
        for k in range(n_periods):
            r = table[k]
            out = law(q.tolist(), r, cpl, pl, d)
            u1, u2 = float(out[0]), float(out[1])
            t0, t1 = k * DT, (k + 1) * DT
            if t0 >= RMS_AFTER_S - 1e-12:
                sq += (q[0] - r[0]) ** 2 + (q[1] - r[4]) ** 2
                cnt += 1
            sol = solve_ivp(held_input_rhs, (t0, t1), q, rtol=IVP_RTOL, atol=IVP_ATOL,
                            args=(b1 * (u1 + d[0]), b2 * (u2 + d[1])), first_step=t1 - t0)
            calls += sol.nfev
            q = sol.y[:, -1]
        elapsed[i] = time.perf_counter() - start
        rms[i] = math.sqrt(sq / cnt) if cnt else math.nan
        final.append(q)
    return IvpRun(elapsed, rms, np.array(final), calls)


def peak_memory_child(n: int) -> tuple[float, float]:
    """Peak RSS [MiB] of a fresh process that simulates n samples x 20 s, and its time [s]."""
    code = (
        "import math, numpy as np, resource\n"
        "from wmr_opt.control.smc import SMCConfig\n"
        "from wmr_opt.model.params import RobotParams, UncertaintyBox\n"
        "from wmr_opt.sim.batch import BatchInputs, RunSettings, simulate_batch\n"
        "from wmr_opt.trajectory import CircleTrajectory\n"
        "rp, box = RobotParams(), UncertaintyBox()\n"
        f"pl = box.sample({n}, np.random.default_rng(0), rp)\n"
        "cp = SMCConfig().parameter_vector(rp, box)\n"
        "tr = CircleTrajectory((0.3, 0.9), 0.5, 0.1, -math.pi / 2, 20.0)\n"
        "r = simulate_batch(tr, BatchInputs(pl, cp, [0.28, 0.395, math.radians(5), 0, 0]),\n"
        "                   RunSettings())\n"
        "print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, r.elapsed_s)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout.split()
    return float(out[0]), float(out[1])


@dataclass(frozen=True)
class Ours:
    """wmr_opt's C kernel timed at 1 thread and at all threads (best of a few runs) [s]."""

    t1_s: float
    tall_s: float
    threads: int
    result: BatchResult


def load() -> str:
    """The load average over 1, 5 and 15 min and the core count, as one phrase."""
    one, five, fifteen = os.getloadavg()
    return f"load average {one:.2f}, {five:.2f}, {fifteen:.2f} on {os.cpu_count()} cores"


def time_ours(plants: PlantBatch, cp: np.ndarray, threads: int | None, repeats: int = 3
              ) -> tuple[float, BatchResult]:
    """Best wall-clock simulation time [s] of the full run over ``repeats``, and a result."""
    best, res = math.inf, None
    for _ in range(repeats):
        res = simulate_batch(TRAJ, BatchInputs(plants, cp, Q0), RunSettings(), threads=threads)
        best = min(best, res.elapsed_s)
    return best, res


def rate(seconds: float, sample_steps: float) -> str:
    """Throughput of a run as text: M sample-steps/s and wall-clock ns per sample-step."""
    per = sample_steps / seconds
    speed = f"{per / 1e6:.2f} M" if per >= 1e6 else f"{per / 1e3:.2f} k"
    return f"{speed} sample-steps/s, {1e9 / per:.4g} ns per sample-step"


def plural_threads(count: int) -> str:
    """``"1 thread"``, ``"2 threads"``."""
    return f"{count} thread{'' if count == 1 else 's'}"


def times(factor: float) -> str:
    """A speed ratio as text, e.g. ``7.5x`` or ``6257x``."""
    return f"{factor:.1f}x" if factor < 100 else f"{factor:.0f}x"


def ratio(t_rival: float, ours: Ours) -> str:
    """wmr_opt's speed-up over a single-threaded rival, at equal and at all threads."""
    return (f"wmr_opt is {times(t_rival / ours.t1_s)} faster at equal threads (1 vs 1); "
            f"{times(t_rival / ours.tall_s)} with its {plural_threads(ours.threads)} vs "
            "the rival's 1")


def report_ours(plants: PlantBatch, cp: np.ndarray) -> Ours:
    """Time the C kernel at 1 thread and at all cores; print both."""
    n = len(plants)
    cores = os.cpu_count() or 1
    # what sim/batch.py does with threads=None: one per core, at most one per 64 samples
    n_threads = max(1, min(cores, n // 64 if n >= 128 else 1))
    t1, res = time_ours(plants, cp, 1)
    tall, _ = time_ours(plants, cp, None)
    print(f"wmr_opt ({res.backend}), 1 thread: {t1:.3f} s  ->  {rate(t1, n * STEPS)}")
    print(f"wmr_opt ({res.backend}), all threads (the default: {n_threads} on {cores} cores): "
          f"{tall:.3f} s  ->  {rate(tall, n * STEPS)}; {t1 / tall:.2f}x the 1-thread speed   "
          "(target <= 1.5 s)")
    print(f"  (best of 3 runs each; diverged: {int(res.metrics['diverged'].sum())}, worst "
          f"t_settle_1mm = {np.max(res.metrics['t_settle_1mm_s']):.3f} s)")
    return Ours(t1, tall, n_threads, res)


def report_numpy_rival(plants: PlantBatch, ours: Ours, quick: bool) -> None:
    """Time the hand-written NumPy loop (one thread) and check it against wmr_opt."""
    n = len(plants)
    run_steps = 2000 if quick else STEPS
    t0 = time.perf_counter()
    rms = numpy_rival(plants.params, plants.disturbance_Nm, run_steps)
    measured = time.perf_counter() - t0
    t_np = measured * STEPS / run_steps
    how = (f"measured {n} samples x {run_steps} steps in {measured:.2f} s, scaled linearly "
           f"in steps x {STEPS}/{run_steps}" if run_steps < STEPS
           else f"measured in full: {n} samples x {STEPS} steps")
    print(f"plain NumPy loop, 1 thread: {t_np:.2f} s ({how})  ->  {rate(t_np, n * STEPS)}")
    print(f"  {ratio(t_np, ours)}   (target >= 4x)")
    if run_steps == STEPS:
        ref = ours.result.metrics["rms_error_m"]
        dev = np.median(np.abs(rms - ref) / ref)
        print(f"  same loop check: median relative difference of the RMS error [m] "
              f"{dev:.2e}")


def report_ivp(plants: PlantBatch, cp: np.ndarray, ours: Ours, quick: bool) -> None:
    """Time the solve_ivp rival on k samples x 20 s, scale to N, check its tracking."""
    n = len(plants)
    k = min(n, 2 if quick else 20)
    sub = PlantBatch(plants.params[:k], plants.disturbance_Nm[:k])
    run = solve_ivp_rival(sub, cp, STEPS)
    total = float(run.elapsed_s.sum())
    t_ivp = total * n / k
    print(f"solve_ivp, 1 thread (RK45, rtol {IVP_RTOL:g}, atol {IVP_ATOL:g}, one call per "
          f"{DT * 1e3:g} ms control period with the torque held, NumPy right-hand side):")
    print(f"  measured {k} samples x {STEPS * DT:g} s ({STEPS} control periods each): "
          f"{total:.1f} s in all, {run.elapsed_s.mean():.2f} s per sample "
          f"(min {run.elapsed_s.min():.2f} s, max {run.elapsed_s.max():.2f} s), "
          f"{run.rhs_calls / (k * STEPS):.1f} right-hand-side calls per period")
    print(f"  scaled to N = {n} linearly in samples ({total:.1f} s x {n}/{k}; samples are "
          f"independent and equally long): {t_ivp:.0f} s  ->  {rate(t_ivp, n * STEPS)}")
    print(f"  {ratio(t_ivp, ours)}")
    ref = ours.result.metrics["rms_error_m"][:k]
    rel = np.abs(run.rms_error_m - ref) / ref
    dq = np.max(np.abs(run.final_state - ours.result.final_state[:k]))
    verdict = "agree" if np.all(rel < 0.03) else "DISAGREE (> 3 %)"
    print(f"  tracking check (sign switching, no boundary layer): RMS error after "
          f"{RMS_AFTER_S:g} s per sample, solve_ivp vs wmr_opt: max relative difference "
          f"{np.max(rel):.1e} over {k} samples ({verdict}); RMS {ref.min() * 1e6:.1f} to "
          f"{ref.max() * 1e6:.1f} um; final states within {dq:.1e} (m, rad, m/s, rad/s)")


def report_numpy_path(plants: PlantBatch, cp: np.ndarray, ours: Ours) -> None:
    """Time wmr_opt's NumPy path (one thread) on a part of the run and scale to the whole."""
    n = len(plants)
    k, run_steps = min(n, 1000), 500
    sub = PlantBatch(plants.params[:k], plants.disturbance_Nm[:k])
    res = simulate_batch(TRAJ, BatchInputs(sub, cp, Q0), RunSettings(duration_s=run_steps * DT),
                         backend="numpy")
    t_gen = res.elapsed_s * (n / k) * (STEPS / run_steps)
    print(f"wmr_opt NumPy path (no compiler), 1 thread: {t_gen:.1f} s (measured {k} samples x "
          f"{run_steps} steps in {res.elapsed_s:.2f} s, scaled linearly x {n}/{k} in samples "
          f"and x {STEPS}/{run_steps} in steps)  ->  {rate(t_gen, n * STEPS)}")
    print(f"  {times(t_gen / ours.t1_s)} slower than the C kernel at 1 thread, "
          f"{times(t_gen / ours.tall_s)} slower than it at {plural_threads(ours.threads)}")


def camera_settings(kind: str, predict: bool, duration_s: float = STEPS * DT) -> RunSettings:
    """Run settings of the camera row with the estimator ``kind`` (1 kHz)."""
    loop = CameraLoop(CAMERA, EstimatorConfig(kind=kind, predict=predict),
                      NoiseGrid.constant(CAMERA.position_noise_mm * 1e-3),
                      RP.wheel_radius_m, RP.half_track_m)
    return RunSettings(duration_s=duration_s, camera=loop)


def time_settings(plants: PlantBatch, cp: np.ndarray, settings: RunSettings, repeats: int
                  ) -> tuple[float, BatchResult]:
    """Best wall-clock simulation time [s] over ``repeats`` at all threads, and a result."""
    best, res = math.inf, None
    for _ in range(repeats):
        res = simulate_batch(TRAJ, BatchInputs(plants, cp, Q0), settings)
        best = min(best, res.elapsed_s)
    return best, res


def outcome(res: BatchResult, camera: bool = True) -> str:
    """Tracking (and, for the camera loop, estimate) figures of a run (sample medians)."""
    m = res.metrics
    text = (f"diverged {int(m['diverged'].sum())}, median RMS error "
            f"{np.median(m['rms_error_m']) * 1e3:.2f} mm")
    if camera:
        text += (f", estimate {np.median(m['estimate_position_rms_m']) * 1e3:.2f} mm, "
                 f"{np.median(m['frames_dropped']):.0f} frames lost")
    return text


def report_camera(plants: PlantBatch, repeats: int, table: bool) -> None:
    """Time the camera loop (EKF + predict) against the ideal loop; the estimator table."""
    n = len(plants)
    cp = dataclasses.replace(SMCConfig(), boundary_layer=CAMERA_PHI).parameter_vector(RP, BOX)
    cores = os.cpu_count() or 1
    n_threads = max(1, min(cores, n // 64 if n >= 128 else 1))
    t0 = time.perf_counter()
    simulate_batch(TRAJ, BatchInputs(plants, cp, Q0), camera_settings("ekf", True, 0.1))
    simulate_batch(TRAJ, BatchInputs(plants, cp, Q0), RunSettings(duration_s=0.01))
    print(f"camera kernel build/compile/load: {time.perf_counter() - t0:.2f} s (cached after "
          "the first run)")
    m = CAMERA
    print(f"camera loop (issue 12): {n} samples x 20 s, {m.camera_rate_hz:g} Hz camera, "
          f"{m.latency_s * 1e3:g} ms latency, {m.position_noise_mm:g} mm / "
          f"{m.heading_noise_deg:g} deg noise, {m.frame_drop_probability:.0%} frames lost, "
          f"{m.encoder_counts_per_rev} counts/rev, boundary layer {CAMERA_PHI}, "
          f"{plural_threads(n_threads)} (the default on {cores} cores), best of {repeats}:")
    t_ideal, r_ideal = time_settings(plants, cp, RunSettings(), repeats)
    t_cam, r_cam = time_settings(plants, cp, camera_settings("ekf", True), repeats)
    print(f"  ideal loop:        {t_ideal:.3f} s  ->  {rate(t_ideal, n * STEPS)}; "
          f"{outcome(r_ideal, camera=False)}")
    print(f"  EKF, predict=true: {t_cam:.3f} s  ->  {rate(t_cam, n * STEPS)}; "
          f"{outcome(r_cam)}")
    verdict = "met" if t_cam <= 3.0 else "NOT met"
    print(f"  camera loop / ideal loop: {t_cam / t_ideal:.2f}x   (target <= 3 s: {verdict})")
    if not table:
        return
    print(f"  estimators at N = {n} ({plural_threads(n_threads)}, best of 2 runs each):")
    print("    kind           predict   time [s]   x ideal   outcome")
    for kind, predict in VARIANTS:
        t, res = time_settings(plants, cp, camera_settings(kind, predict), 2)
        print(f"    {kind:<14} {str(predict).lower():<8} {t:9.3f}   {t / t_ideal:7.2f}   "
              f"{outcome(res)}")


def main() -> None:
    """Run the benchmark and print every figure with its unit."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=1000)
    ap.add_argument("--quick", action="store_true",
                    help="shorter rival runs (NumPy loop 2000 steps, solve_ivp 2 samples)")
    ap.add_argument("--camera-only", action="store_true",
                    help="only the camera-loop rows (issue 12)")
    args = ap.parse_args()
    n = args.samples
    plants = BOX.sample(n, np.random.default_rng(0), RP)
    cp = SMCConfig().parameter_vector(RP, BOX)
    print(f"benchmark: {n} samples x {STEPS} steps (20 s at 1 kHz), sign switching, "
          f"paper gains, +-20 % box; {load()}")
    if args.camera_only:
        report_camera(plants, 3, table=True)
        print(f"at the end: {load()}")
        return
    if kernel.find_compiler() is None:
        print("no C compiler: wmr_opt runs its NumPy path")
    t0 = time.perf_counter()
    # build + compile (cached)
    simulate_batch(TRAJ, BatchInputs(plants, cp, Q0), RunSettings(duration_s=0.01))
    print(f"kernel build/compile/load: {time.perf_counter() - t0:.2f} s (cached after the "
          "first run)")
    ours = report_ours(plants, cp)
    print("rivals, each on 1 thread (NumPy and SciPy do not thread these loops):")
    report_numpy_rival(plants, ours, args.quick)
    report_ivp(plants, cp, ours, args.quick)
    report_numpy_path(plants, cp, ours)
    rss, el = peak_memory_child(10000)
    print(f"N = 10 000 (all threads): {el:.2f} s of simulation, peak memory {rss:.0f} MiB "
          "(target < 2048 MiB)")
    report_camera(plants, 3, table=not args.quick)
    print(f"this process peak memory: "
          f"{resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024:.0f} MiB")
    print(f"at the end: {load()}")


if __name__ == "__main__":
    main()
