"""The camera loop in NumPy: a readable reference of the camera kernel, tick by tick.

The same loop as :mod:`.camera_kernel` (docs/camera_loop.md §1), vectorised over the samples
and written for reading, not speed: the frame schedule of :func:`.camera.frame_schedule`,
the noise stream of docs/camera_loop.md §4 (the C kernel's own counter-based generator,
so both draw the same deviates and lose the same frames), the estimator behind
:class:`~wmr_opt.control.estimators.Estimator`, the law and the plant's RK4 step generated
from the same CasADi functions as the kernel's (:func:`.kernel.numpy_functions`), the
encoders, and the accumulators of :mod:`.accumulators`. Where the C kernel compiles its
formulas with ``-ffast-math``, this evaluates them in IEEE order: the two agree to
rounding (``tests/sim/test_camera_reference.py`` measures how closely), not bit for bit.

``simulate_batch(..., backend="numpy")`` runs the camera loop here.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import TYPE_CHECKING

import numpy as np

from wmr_opt.control.estimator import EstimatorKind, estimate_errors
from wmr_opt.control.estimators import (
    EstimatorSettings,
    Frame,
    TickInputs,
    evaluate,
    make_estimator,
)
from wmr_opt.control.smc import CONTROLLER_PARAM_NAMES
from wmr_opt.sim import kernel as kern
from wmr_opt.sim.accumulators import SIGNAL_NAMES, updated
from wmr_opt.sim.camera_kernel import OPTION_NAMES

if TYPE_CHECKING:
    from wmr_opt.sim.batch import _KernelArrays

_U64 = np.uint64


def mix64(z: np.ndarray) -> np.ndarray:
    """The splitmix64 finaliser of unsigned 64-bit integers (wrapping arithmetic)."""
    z = np.asarray(z, dtype=_U64) + _U64(0x9E3779B97F4A7C15)
    z = (z ^ (z >> _U64(30))) * _U64(0xBF58476D1CE4E5B9)
    z = (z ^ (z >> _U64(27))) * _U64(0x94D049BB133111EB)
    return z ^ (z >> _U64(31))


def sample_keys(seed: int, noise_seeds: np.ndarray) -> np.ndarray:
    """Each sample's key: ``mix64(seed * 0x632BE59BD9B4E019 xor s_i)`` (docs §4)."""
    with np.errstate(over="ignore"):
        scaled = np.array([seed], dtype=_U64) * _U64(0x632BE59BD9B4E019)
        return mix64(scaled ^ np.asarray(noise_seeds).astype(_U64))


def uniforms(keys: np.ndarray, frame: int, count: int = 5) -> np.ndarray:
    """Frame ``frame``'s ``count`` uniforms in (0, 1) per sample, shape ``(count, n)``."""
    counters = np.arange(8 * frame, 8 * frame + count, dtype=_U64)
    bits = mix64(keys[None, :] ^ mix64(counters)[:, None]) >> _U64(11)
    return (bits.astype(float) + 0.5) * 2.0 ** -53


def noise_factors(grid: np.ndarray, header: dict[str, float], x: np.ndarray, y: np.ndarray
                  ) -> np.ndarray:
    """The position noise's Cholesky factors ``l11, l21, l22`` at ``(x, y)``, ``(3, n)``.

    Bilinear on the grid (``grid``: ``(ny, nx, 3)``, ``header`` its ``grid_*`` options),
    clamped to its edge.
    """
    nx, ny = header["grid_nx"], header["grid_ny"]
    gx = np.clip((x - header["grid_x0_m"]) / header["grid_dx_m"], 0.0, nx - 1.0)
    gy = np.clip((y - header["grid_y0_m"]) / header["grid_dy_m"], 0.0, ny - 1.0)
    fx0 = np.minimum(np.floor(gx), max(nx - 2.0, 0.0))
    fy0 = np.minimum(np.floor(gy), max(ny - 2.0, 0.0))
    fx, fy = gx - fx0, gy - fy0
    ix, iy = fx0.astype(np.int64), fy0.astype(np.int64)
    jx, jy = ix + int(nx > 1.5), iy + int(ny > 1.5)
    g = grid.reshape(int(ny), int(nx), 3)
    return ((1.0 - fy) * ((1.0 - fx) * g[iy, ix].T + fx * g[iy, jx].T)
            + fy * ((1.0 - fx) * g[jy, ix].T + fx * g[jy, jx].T))


def draw_frame(index: int, tick: int, q: np.ndarray, keys: np.ndarray, grid: np.ndarray,
               opts: dict[str, float]) -> Frame:
    """Frame ``index`` exposed at ``tick`` of the true states ``q`` ``(5, n)`` (docs §4)."""
    u1, u2, u3, u4, u5 = uniforms(keys, index)
    rad1, rad2 = np.sqrt(-2.0 * np.log(u1)), np.sqrt(-2.0 * np.log(u3))
    n1, n2 = rad1 * np.cos(2 * math.pi * u2), rad1 * np.sin(2 * math.pi * u2)
    n3 = rad2 * np.cos(2 * math.pi * u4)
    l11, l21, l22 = noise_factors(grid, opts, q[0], q[1])
    pose = np.stack([q[0] + l11 * n1, q[1] + l21 * n1 + l22 * n2,
                     q[2] + opts["heading_std_rad"] * n3])
    return Frame(index, tick, pose, q.copy(), u5 < opts["drop_probability"])


def estimator_settings(opts: dict[str, float], cpar: np.ndarray) -> EstimatorSettings:
    """The estimators' settings from the kernel's options and controller parameters."""
    rows = [CONTROLLER_PARAM_NAMES.index(name) for name in ("beta_hat1", "beta_hat2")]
    return EstimatorSettings(
        kind=EstimatorKind(int(opts["kind"])), predict=opts["predict"] != 0.0,
        dt_s=opts["dt_s"], beta_hat=np.ascontiguousarray(cpar[:, rows].T),
        position_var_m2=opts["ekf_pos_var_m2"], heading_var_rad2=opts["ekf_head_var_rad2"],
        prior_std=(opts["prior_v_mps"], opts["prior_w_radps"]),
        process_noise=(opts["accel_noise"], opts["yaw_accel_noise"]),
        encoder_var=(opts["enc_var_v"], opts["enc_var_w"]),
        filter_period=int(opts["filter_period"]), counts_per_rev=opts["counts_per_rev"],
        r_hat_m=opts["r_hat_m"], b_hat_m=opts["b_hat_m"])


def run_camera_reference(accel_estimate: str, arrays: _KernelArrays, record: bool,
                         progress: Callable[[int, int], None] | None = None,
                         variant: tuple[bool, bool, bool] = (True, True, False)
                         ) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """Run the camera loop of ``arrays`` (:func:`wmr_opt.sim.batch.simulate_batch`'s layout).

    Parameters
    ----------
    accel_estimate : str
        The law's acceleration estimate.
    arrays : _KernelArrays
        The run's arrays, with their camera part.
    record : bool
        Keep the trace, ``(K, len(TRACE_NAMES), N)``.
    progress : callable, optional
        Called as ``progress(done, total)`` in control periods.
    variant : tuple of bool
        The law variant ``(blend, arrival, blend_always)``.

    Returns
    -------
    acc : numpy.ndarray
        The accumulators, ``(len(ACC_NAMES), N)``.
    q_end : numpy.ndarray
        Final states, ``(N, 5)``.
    trace : numpy.ndarray or None
        The trace when recorded.
    """
    a, cam = arrays, arrays.camera
    opts = dict(zip(OPTION_NAMES, (float(v) for v in a.opts), strict=True))
    law, step = kern.numpy_functions(accel_estimate, *variant)
    update = kern.numpy_accumulator_update()
    n, dt, h = a.q0.shape[0], opts["dt_s"], a.step_s
    q = a.q0.T.copy()
    pl = [a.params[:, j] for j in range(5)]
    cp = [a.cpar[:, j] for j in range(a.cpar.shape[1])]
    dc, da = a.dconst.T, a.damp.T
    estimator = make_estimator(estimator_settings(opts, a.cpar), n)
    keys = sample_keys(int(opts["seed"]), cam.seeds)
    inputs = TickInputs([np.zeros((2, n))], [np.zeros((2, n))])
    frames: dict[int, Frame] = {}
    wheel_k = 0.5 * h * (opts["counts_per_rev"] / (2 * math.pi)) / a.params[:, 2]
    wheels = np.zeros((2, n))
    acc = dict(zip(kern.ACC_NAMES, kern.initial_accumulators(n), strict=True))
    rows = [kern.ACC_NAMES[j] for j in updated(kern.ACCUMULATORS)]
    trace = np.empty((a.n_periods, len(kern.TRACE_NAMES), n)) if record else None
    for k in range(a.n_periods):
        t = opts["t0_s"] + k * dt
        f_exp, f_arr, _e_arr = (int(v) for v in cam.schedule[k])
        # 1. the estimate carried one tick; 2. a frame exposed; 3. a frame arrives
        if k > 0:
            estimator.tick(k, inputs)
        dropped = np.zeros(n)
        if f_exp >= 0:
            frames[f_exp] = draw_frame(f_exp, k, q, keys, cam.grid, opts)
            estimator.expose(frames[f_exp], k)
            dropped = frames[f_exp].lost.astype(float)
        if f_arr >= 0:
            estimator.arrive(frames.pop(f_arr), k, inputs)
        # 4. the law on the estimate, the checks and the metrics
        est = estimator.estimate()
        ref = a.table[k] if est.row is None else a.table[est.row].T
        wv = a.wave[k * a.n_sub]
        with np.errstate(all="ignore"):
            out = law(list(est.z), ref, cp, pl, list(dc + da * wv[0]))
        u1, u2, tau1, tau2, s1, s2, pn, sat, arr = (
            np.broadcast_to(np.asarray(x, float), (n,)) for x in out)
        e_pos2, e_head2, e_speed2 = evaluate(estimate_errors(), n, est.z,
                                             q if est.truth is None else est.truth)
        has = est.has
        u1, u2, tau1, tau2, s1, s2 = (np.where(has, x, 0.0) for x in (u1, u2, tau1, tau2, s1,
                                                                     s2))
        pn, sat, arr = np.where(has, pn, 1e300), np.where(has, sat, 0.0), np.where(has, arr, 0.0)
        e_pos2, e_head2, e_speed2 = (np.where(has, e[0], 0.0) for e in (e_pos2, e_head2,
                                                                         e_speed2))
        r_now = a.table[k]
        err = np.sqrt((q[0] - r_now[0]) ** 2 + (q[1] - r_now[4]) ** 2)
        live = kern.numpy_tick_checks(acc, t, list(q), u1, u2, err, arr, opts["error_bound_m"])
        lv = live.astype(float)
        u1, u2, tau1, tau2 = lv * u1, lv * u2, lv * tau1, lv * tau2
        if trace is not None:
            zhat = np.where(has[None, :], est.z, np.nan)
            for j, val in enumerate((*q, tau1, tau2, s1, s2, pn, err, *zhat)):
                trace[k, j] = val
        after = lv if t >= opts["rms_after_s"] - 1e-12 else np.zeros(n)
        sig = dict(t=t, err=err, tau1=tau1, tau2=tau2, s1=s1, s2=s2, pn=pn, sat=sat, live=lv,
                   after=after, est_pos2=e_pos2, est_head2=e_head2, est_speed2=e_speed2,
                   est_after=after * has, dropped=dropped)
        with np.errstate(all="ignore"):
            new = update(list(acc.values()), [sig[name] for name in SIGNAL_NAMES])
        acc.update(zip(rows, new, strict=True))
        # 5. the plant, and the wheel angles in counts (trapezoid on the wheel speeds)
        for j in range(a.n_sub):
            w3 = a.wave[k * a.n_sub + j]
            with np.errstate(all="ignore"):
                qn = step(list(q), [u1, u2], list(dc + da * w3[0]), list(dc + da * w3[1]),
                          list(dc + da * w3[2]), pl, h)
            speeds = q[3:5].copy()
            q = np.where(live[None, :], np.stack(qn), q)
            sv, sw = speeds[0] + q[3], speeds[1] + q[4]
            wheels += wheel_k * np.stack([sv + a.params[:, 3] * sw, sv - a.params[:, 3] * sw])
        inputs.u.append(np.stack([u1, u2]))
        inputs.counts.append(np.floor(wheels))
        if progress is not None:
            progress(k + 1, a.n_periods)
    out = np.stack([np.broadcast_to(acc[name], (n,)) for name in kern.ACC_NAMES])
    return out, q.T.copy(), trace
