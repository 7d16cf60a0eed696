"""Benchmark of the batch simulator (issue 2).

1000 samples x 20 s at 1 kHz (20 000 steps), sign() switching, the paper's gains, plant
parameters drawn from the +-20 % box. Prints sample-steps per second for wmr_opt's
compiled kernel and, measured in the same run, the ratio against

* a plain NumPy-vectorised implementation of the same loop, written here by hand from
  docs/equations.md (the usual way to write it in Python), run in full;
* ``scipy.integrate.solve_ivp`` one sample at a time (RK45 between control instants, the
  controller under a zero-order hold), extrapolated from a few samples and seconds;
* wmr_opt's own pure NumPy path (used where no C compiler exists), extrapolated.

Also the peak resident memory of a child process that runs N = 10 000 (target < 2 GiB).

Run: ``python benchmarks/bench_sim.py [--samples 1000] [--quick]``.
"""

from __future__ import annotations

import argparse
import math
import resource
import subprocess
import sys
import time

import numpy as np
from scipy.integrate import solve_ivp

from wmr_opt.control.smc import SMCConfig
from wmr_opt.model.params import RobotParams, UncertaintyBox
from wmr_opt.sim import kernel
from wmr_opt.sim.batch import BatchInputs, RunSettings, simulate_batch
from wmr_opt.trajectory import CircleTrajectory

RP, BOX = RobotParams(), UncertaintyBox()
Q0 = np.array([0.28, 0.395, math.radians(5.0), 0.0, 0.0])
TRAJ = CircleTrajectory((0.3, 0.9), 0.5, 0.1, -math.pi / 2, 20.0)
DT = 1e-3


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


def solve_ivp_rival(params: np.ndarray, dist: np.ndarray, steps: int) -> float:
    """One sample at a time: controller (CasADi function) then solve_ivp over each period."""
    from wmr_opt.control.smc import control_law

    law = control_law("nominal")
    cp = SMCConfig().parameter_vector(RP, BOX)
    start = time.perf_counter()
    for i in range(params.shape[0]):
        q = Q0.copy()
        m, inertia, r, b, iw = params[i]
        b1 = 1.0 / (r * (m + 2 * iw / r**2))
        b2 = b * r / (inertia * r**2 + 2 * iw * b**2)
        for k in range(steps):
            t = k * DT
            ref = TRAJ.evaluate(np.array(t))
            rv = np.concatenate([ref.x.ravel(), ref.y.ravel()])
            out = law(q, rv, cp, params[i], dist[i])
            u1, u2 = float(out[0]), float(out[1])
            a1, a2 = b1 * (u1 + dist[i, 0]), b2 * (u2 + dist[i, 1])

            def rhs(_t: float, z: np.ndarray, a1: float = a1, a2: float = a2) -> list:
                return [z[3] * math.cos(z[2]), z[3] * math.sin(z[2]), z[4], a1, a2]

            q = solve_ivp(rhs, (t, t + DT), q, rtol=1e-9, atol=1e-12).y[:, -1]
    return time.perf_counter() - start


def peak_memory_child(n: int) -> float:
    """Peak RSS [MiB] of a fresh process that simulates n samples x 20 s."""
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


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=1000)
    ap.add_argument("--quick", action="store_true", help="shorter rival runs")
    args = ap.parse_args()
    n, steps = args.samples, 20000
    plants = BOX.sample(n, np.random.default_rng(0), RP)
    cp = SMCConfig().parameter_vector(RP, BOX)
    print(f"benchmark: {n} samples x {steps} steps (20 s at 1 kHz), sign switching, "
          f"paper gains, +-20 % box")
    if kernel.find_compiler() is None:
        print("no C compiler: wmr_opt runs its NumPy path")
    t0 = time.perf_counter()
    # build + compile (cached)
    simulate_batch(TRAJ, BatchInputs(plants, cp, Q0), RunSettings(duration_s=0.01))
    print(f"kernel build/compile/load: {time.perf_counter() - t0:.2f} s (cached after the "
          "first run)")
    best = math.inf
    for _ in range(3):
        res = simulate_batch(TRAJ, BatchInputs(plants, cp, Q0), RunSettings())
        best = min(best, res.elapsed_s)
    ours = n * steps / best
    print(f"wmr_opt ({res.backend}): {best:.3f} s  ->  {ours / 1e6:.1f} M sample-steps/s, "
          f"{1e9 / ours:.1f} ns per sample-step   (target <= 1.5 s)")
    print(f"  diverged: {int(res.metrics['diverged'].sum())}, worst t_settle_1mm = "
          f"{np.max(res.metrics['t_settle_1mm_s']):.3f} s")

    rival_steps = 2000 if args.quick else steps
    t0 = time.perf_counter()
    rms = numpy_rival(plants.params, plants.disturbance_Nm, rival_steps)
    t_np = (time.perf_counter() - t0) * steps / rival_steps
    print(f"plain NumPy loop: {t_np:.2f} s ({1e9 * t_np / (n * steps):.0f} ns per "
          f"sample-step{', extrapolated' if rival_steps < steps else ''})  ->  wmr_opt is "
          f"{t_np / best:.1f}x faster (target >= 4x)")
    if rival_steps == steps:
        dev = np.median(np.abs(rms - res.metrics["rms_error_m"]) / res.metrics["rms_error_m"])
        print(f"  same loop check: median relative RMS-error difference {dev:.2e}")

    k_samples, k_steps = 2, 500 if args.quick else 2000
    t_ivp = solve_ivp_rival(plants.params[:k_samples], plants.disturbance_Nm[:k_samples],
                            k_steps) * (n / k_samples) * (steps / k_steps)
    print(f"solve_ivp per sample: {t_ivp:.0f} s extrapolated from {k_samples} samples x "
          f"{k_steps} steps  ->  wmr_opt is {t_ivp / best:.0f}x faster")

    npath_n, npath_steps = 1000, 500
    t0 = time.perf_counter()
    simulate_batch(TRAJ, BatchInputs(plants, cp, Q0), RunSettings(duration_s=npath_steps * DT),
                   backend="numpy")
    t_gen = (time.perf_counter() - t0) * (n / npath_n) * (steps / npath_steps)
    print(f"wmr_opt NumPy path (no compiler): {t_gen:.1f} s extrapolated  ->  "
          f"{t_gen / best:.1f}x slower than the C kernel")
    rss, el = peak_memory_child(10000)
    print(f"N = 10 000: {el:.2f} s of simulation, peak memory {rss:.0f} MiB (target < 2048)")
    print(f"this process peak memory: "
          f"{resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024:.0f} MiB")


if __name__ == "__main__":
    main()
