"""The camera-loop kernel: the batch kernel with frames, latency, noise, encoders, estimator.

Same structure as :mod:`wmr_opt.sim.kernel` (N samples in SIMD lanes, the law and the
plant step generated from CasADi), with, at every control period (the kernel's tick):

1. the wheel encoders read (counts of the true wheel angles) and the tick's inputs — the
   torque applied over the last period and the encoder speeds — stored in a ring buffer;
   the running estimate carried one tick (the EKF's predict and encoder update; the
   nominal model for ``predict`` with the other estimators);
2. at a frame's exposure, its pose measured with noise drawn from the sample's stream and
   put in a ring of frames in flight (with the true state, and whether it is lost);
3. at its arrival, the estimator takes it (docs/camera_loop.md): ``"ideal"`` the true
   state at the exposure, ``"differentiate"`` the pose with finite-difference speeds,
   ``"ekf"`` a camera update; with ``predict``, at the exposure time through the frame's
   clone (:mod:`.camera_clones`);
4. the law on the estimate (the reference at the estimate's time without ``predict``),
   the torque zero until a first frame has arrived; metrics as in the ideal loop, plus the
   estimate's errors against the truth at the time it describes;
5. the plant's RK4 steps and the wheel angles (trapezoid on the wheel speeds).

Frame times are shared by all samples (the schedule), so every loop over ticks is outside
the SIMD loop over samples; only losses differ per sample, as masks.

The C is the Jinja2 template ``templates/camera_kernel.c.j2``; this module fills it with
the snippets generated from the CasADi functions of :mod:`wmr_opt.control.estimator`, the
shared options of :data:`CAMERA_OPTIONS` (unpacked by name) and the estimator kinds of
:class:`~wmr_opt.control.estimator.EstimatorKind` (a C enum). Its NumPy reference is
:mod:`.camera_reference`.
"""

from __future__ import annotations

import ctypes
import string
from dataclasses import dataclass
from functools import cache

import jinja2

from wmr_opt.control.estimator import (
    N_P,
    EstimatorKind,
    differentiated_state,
    ekf_camera_update,
    ekf_covariance_step,
    ekf_covariance_step_euler,
    ekf_encoder_terms,
    ekf_encoder_update,
    ekf_initial,
    ekf_mean_step,
    estimate_errors,
    nominal_step,
)
from wmr_opt.control.smc import CONTROLLER_PARAM_NAMES, REFERENCE_NAMES, control_law
from wmr_opt.sim import camera_clones as clones
from wmr_opt.sim import camera_layout as layout
from wmr_opt.sim.accumulators import ACCUMULATORS, SIGNAL_NAMES, accumulator_names, emit_update
from wmr_opt.sim.accumulators import updated as updated_rows
from wmr_opt.sim.codegen import C_TRIG
from wmr_opt.sim.kernel import (
    LAW_OUTPUTS,
    SUBSTEP_CALL,
    TICK_CHECKS,
    TRACE_NAMES,
    CompiledKernel,
    build_kernel,
    law_function,
    step_function,
)

N_REF = len(REFERENCE_NAMES)
N_CPAR = len(CONTROLLER_PARAM_NAMES)


@dataclass(frozen=True)
class KernelOption:
    """One shared option of the camera kernel (an entry of its ``opt`` array).

    Attributes
    ----------
    name : str
        The option's name, in :func:`~wmr_opt.sim.camera.camera_options` and as the C local
        the kernel unpacks it into.
    ctype : str
        The local's C type: ``double``, or ``int64_t`` / ``uint64_t`` for the whole numbers
        the array carries as doubles. The estimator's kind and ``predict`` stay doubles
        (compared by equality): a conversion more in the kernel's prologue renumbers GCC's
        values, and under ``-ffast-math`` the order in which it reassociates sums follows
        that numbering, so the results would round differently.
    doc : str
        What it is, with its unit.
    """

    name: str
    ctype: str
    doc: str


#: The camera kernel's shared options (its ``opt`` array), in order: the one definition
#: the array (:func:`~wmr_opt.sim.camera.camera_options`) and the C's unpacking of it
#: (``templates/camera_kernel.c.j2``) are made from.
CAMERA_OPTIONS = (
    KernelOption("dt_s", "double", "control period, the kernel's tick [s]"),
    KernelOption("rms_after_s", "double", "start of the metrics' RMS window [s]"),
    KernelOption("error_bound_m", "double", "tracking error that stops a sample [m]"),
    KernelOption("t0_s", "double", "time of tick 0 [s]"),
    KernelOption("kind", "double", "the estimator, an EstimatorKind code"),
    KernelOption("predict", "double", "1: carry the estimate over the latency, else 0"),
    KernelOption("counts_per_rev", "double", "encoder counts per wheel revolution (0: none)"),
    KernelOption("drop_probability", "double", "probability that a frame is lost"),
    KernelOption("heading_std_rad", "double", "camera heading noise [rad]"),
    KernelOption("seed", "uint64_t", "the measurement's noise seed"),
    KernelOption("r_hat_m", "double", "nominal wheel radius of the encoders [m]"),
    KernelOption("b_hat_m", "double", "nominal half-track of the encoders [m]"),
    KernelOption("ekf_pos_var_m2", "double", "EKF: assumed camera position variance [m^2]"),
    KernelOption("ekf_head_var_rad2", "double", "EKF: assumed camera heading variance [rad^2]"),
    KernelOption("accel_noise", "double", "EKF: process noise on dv/dt [m/s^2/sqrt(Hz)]"),
    KernelOption("yaw_accel_noise", "double", "EKF: process noise on dw/dt [rad/s^2/sqrt(Hz)]"),
    KernelOption("prior_v_mps", "double", "EKF: prior std of v at its first frame [m/s]"),
    KernelOption("prior_w_radps", "double", "EKF: prior std of w at its first frame [rad/s]"),
    KernelOption("enc_var_v", "double", "EKF: variance of the encoder speed [m^2/s^2]"),
    KernelOption("enc_var_w", "double", "EKF: variance of the encoder yaw rate [rad^2/s^2]"),
    KernelOption("grid_x0_m", "double", "noise grid: x of its first node [m]"),
    KernelOption("grid_y0_m", "double", "noise grid: y of its first node [m]"),
    KernelOption("grid_dx_m", "double", "noise grid: node spacing in x [m]"),
    KernelOption("grid_dy_m", "double", "noise grid: node spacing in y [m]"),
    KernelOption("grid_nx", "double", "noise grid: nodes in x"),
    KernelOption("grid_ny", "double", "noise grid: nodes in y"),
    KernelOption("frame_slots", "int64_t", "slots of the ring of frames in flight"),
    KernelOption("tick_slots", "int64_t", "slots of the ring of tick inputs"),
    KernelOption("filter_period", "int64_t", "EKF: ticks per covariance step and encoder update"),
)
#: Names of :data:`CAMERA_OPTIONS`, in order.
OPTION_NAMES = tuple(option.name for option in CAMERA_OPTIONS)


def _o(name: str) -> str:
    """C: the kernel's local of option ``name`` (a name not in :data:`OPTION_NAMES` fails)."""
    if name not in OPTION_NAMES:
        raise KeyError(f"camera kernel option {name!r}: expected one of {OPTION_NAMES}")
    return name


#: C: the nominal model's ``beta_hat = (1/b1, 1/b2)`` of lane ``i``, from the controller
#: parameters ``cp`` (the rows of ``beta_hat1``, ``beta_hat2`` in CONTROLLER_PARAM_NAMES).
_BETA_HAT = [f"cp[{CONTROLLER_PARAM_NAMES.index(name)} * n + i]"
             for name in ("beta_hat1", "beta_hat2")]
#: C: the camera position covariance the EKF assumes, ``(xx, xy, yy)``: isotropic.
_RPOS = [_o("ekf_pos_var_m2"), "0.0", _o("ekf_pos_var_m2")]
#: C: its heading variance, its prior speed deviations and its encoder speeds' variances.
_RHEAD = [_o("ekf_head_var_rad2")]
_PRIOR = [_o("prior_v_mps"), _o("prior_w_radps")]
_ENC_VAR = [_o("enc_var_v"), _o("enc_var_w")]
_NOISE = [_o("accel_noise"), _o("yaw_accel_noise")]
_DT = [_o("dt_s")]


#: Per-sample rows of the work array before the rings (:mod:`.camera_layout`).
STATE_ROWS = layout.STATE_ROWS
#: Entries per frame slot (:mod:`.camera_layout`).
FRAME_WIDTH = layout.FRAME_WIDTH
#: Entries per tick slot: u1, u2 applied over the tick, the encoders' counts at its end.
TICK_WIDTH = layout.TICK_WIDTH
work_rows = layout.work_rows
_w, _ws, _frame, _tick = layout.w, layout.ws, layout.frame, layout.tick
_block, _dense = layout.block, layout.dense


def _encoder_speeds(slot: str) -> list[str]:
    """C: the encoder speeds ``(v, w)`` over the filter period that ends at tick ``slot``.

    From the count increments since ``filter_period`` ticks before (docs/camera_loop.md §3),
    with the nominal wheel radius and half-track.
    """
    old = f"(({slot}) + {_o('tick_slots')} - {_o('filter_period')}) % {_o('tick_slots')}"
    d_r, d_l = f"({_tick(2, slot)} - {_tick(2, old)})", f"({_tick(3, slot)} - {_tick(3, old)})"
    return [f"enc_scale * ({d_r} + {d_l})", f"enc_scale * ({d_r} - {d_l}) / {_o('b_hat_m')}"]


def _propagate(z: str, p: str, slot: str, mask: str, prefix: str, full: bool,
               terms: bool = False) -> str:
    """C: carry the EKF ``z``/``P`` rows one tick with the inputs of tick ``slot``.

    The mean by the nominal model every tick, with the transition of its steps since the
    last covariance step (rows ``M``, or ``Mr`` for the replay's ``zr``); with ``full``
    (a filter tick) also the covariance over the filter period with that transition (then
    reset) and the encoder update with the count increments over it (from
    ``filter_period`` ticks before tick ``slot``); with ``terms`` also what the clones of
    the frames in flight take from that update (rows ``ga`` .. ``gn``).
    """
    zin, pin, min_ = _ws(z, 5), _ws(p, N_P), _ws("M" if z == "z" else "Mr", 7)
    zt, mt = [f"{prefix}z{j}" for j in range(5)], [f"{prefix}a{j}" for j in range(7)]
    u = [_tick(0, slot), _tick(1, slot)]
    mean = _block(_dense(ekf_mean_step()), [zin, min_, u, _BETA_HAT, _DT], [zt, mt],
                  prefix + "m")
    if not full:
        store = [f"{t} = ({mask}) ? {m} : {t};" for t, m in zip(zin + min_, zt + mt,
                                                             strict=True)]
        return "\n".join(["double " + ", ".join(zt + mt) + ";", mean, *store])
    pt = [f"{prefix}p{j}" for j in range(N_P)]
    tmp = [f"{prefix}e{j}" for j in range(5)], [f"{prefix}f{j}" for j in range(N_P)]
    meas = _encoder_speeds(slot)
    cov = _block(_dense(ekf_covariance_step()), [mt, pin, _NOISE, ["filter_h"]], [pt],
                 prefix + "c")
    enc = _block(_dense(ekf_encoder_update()), [zt, pt, meas, _ENC_VAR, ["enc_gate"]],
                 [tmp[0], tmp[1]], prefix + "b")
    decl = "double " + ", ".join(zt + mt + pt + tmp[0] + tmp[1]) + ";"
    store = [f"{t} = ({mask}) ? {v} : {t};" for t, v in zip(zin + pin, tmp[0] + tmp[1],
                                                         strict=True)]
    store += [f"{t} = ({mask}) ? 0.0 : {t};" for t in min_]
    gains = [_block(_dense(ekf_encoder_terms()), [zt, pt, meas, _ENC_VAR, ["enc_gate"]],
                    [_ws("gk", 10), _ws("gs", 3), _ws("gn", 2)], prefix + "g"),
             *(f"{t} = {v};" for t, v in zip(_ws("ga", 7), mt, strict=True))
             ] if terms else []
    return "\n".join([decl, mean, cov, enc, *gains, *store])


def _propagate_current(slot: str, mask: str, prefix: str, full: bool) -> str:
    """C: the EKF without prediction one tick on (``z``/``P`` rows, tick ``slot``'s inputs).

    The mean by the nominal model; with ``full`` (a filter tick) the covariance with the
    Euler transition at the new mean (:func:`ekf_covariance_step_euler`) and the encoder
    update, as before the clones: no transition is carried (nothing is fused late).
    """
    zin, pin = _ws("z", 5), _ws("P", N_P)
    zt = [f"{prefix}z{j}" for j in range(5)]
    u = [_tick(0, slot), _tick(1, slot)]
    mean = _block(_dense(nominal_step()), [zin, u, _BETA_HAT, _DT], [zt], prefix + "m")
    if not full:
        store = [f"{t} = ({mask}) ? {m} : {t};" for t, m in zip(zin, zt, strict=True)]
        return "\n".join(["double " + ", ".join(zt) + ";", mean, *store])
    pt = [f"{prefix}p{j}" for j in range(N_P)]
    tmp = [f"{prefix}e{j}" for j in range(5)], [f"{prefix}f{j}" for j in range(N_P)]
    meas = _encoder_speeds(slot)
    cov = _block(_dense(ekf_covariance_step_euler()), [zt, pin, _NOISE, ["filter_h"]],
                 [pt], prefix + "c")
    enc = _block(_dense(ekf_encoder_update(True)), [zt, pt, meas, _ENC_VAR, ["enc_gate"]],
                 [tmp[0], tmp[1]], prefix + "b")
    decl = "double " + ", ".join(zt + pt + tmp[0] + tmp[1]) + ";"
    store = [f"{t} = ({mask}) ? {v} : {t};" for t, v in zip(zin + pin, tmp[0] + tmp[1],
                                                         strict=True)]
    return "\n".join([decl, mean, cov, enc, *store])


def _nominal(z: str, slot: str, mask: str, prefix: str) -> str:
    """C: carry the estimate ``z`` one tick with the nominal model and tick ``slot``'s torque."""
    zin = _ws(z, 5)
    zt = [f"{prefix}z{j}" for j in range(5)]
    step = _block(_dense(nominal_step()), [zin, [_tick(0, slot), _tick(1, slot)], _BETA_HAT,
                                           _DT], [zt], prefix + "a")
    store = [f"{t} = ({mask}) ? {s} : {t};" for t, s in zip(zin, zt, strict=True)]
    return "\n".join(["double " + ", ".join(zt) + ";", step, *store])


def _camera_fuse(z: str, p: str, init_flag: str, prefix: str) -> str:
    """C: fuse frame ``slot_f`` into ``z``/``P`` (initialise where ``init_flag`` is 0)."""
    zin, pin = _ws(z, 5), _ws(p, N_P)
    pose = [_frame(0), _frame(1), _frame(2)]
    zc = [f"{prefix}z{j}" for j in range(5)]
    pc = [f"{prefix}p{j}" for j in range(N_P)]
    zi = [f"{prefix}i{j}" for j in range(5)]
    pi = [f"{prefix}q{j}" for j in range(N_P)]
    upd = _block(_dense(ekf_camera_update(True)), [zin, pin, pose, _RPOS, _RHEAD, ["1.0"]],
                 [zc, pc], prefix + "a")
    ini = _block(_dense(ekf_initial()), [pose, _RPOS, _RHEAD, _PRIOR], [zi, pi], prefix + "b")
    decl = "double " + ", ".join(zc + pc + zi + pi) + ";"
    lost = _frame(8)
    init = _w(init_flag)
    store = [f"{t} = ({lost} > 0.5) ? {t} : (({init} > 0.5) ? {c} : {s});"
             for t, c, s in zip(zin + pin, zc + pc, zi + pi, strict=True)]
    store.append(f"{init} = ({lost} > 0.5) ? {init} : 1.0;")
    return "\n".join([decl, upd, ini, *store])


def _init_first() -> str:
    """C: the replay buffer = the filter's start at frame ``slot_f`` where it starts now.

    Where the frame is not lost and the filter has not started (``rinit``); ``any_init``
    tells the kernel whether any lane replays.
    """
    pose = [_frame(0), _frame(1), _frame(2)]
    zi, pi = [f"fi_z{j}" for j in range(5)], [f"fi_p{j}" for j in range(N_P)]
    ini = _block(_dense(ekf_initial()), [pose, _RPOS, _RHEAD, _PRIOR], [zi, pi], "fia")
    rows = _ws("zr", 5) + _ws("Pr", N_P)
    return "\n".join([
        "double " + ", ".join(zi + pi) + ";", ini,
        *(f"{t} = {v};" for t, v in zip(rows, zi + pi, strict=True)),
        *(f"{t} = 0.0;" for t in _ws("Mr", 7)),
        f"{_w('rinit')} = ({_frame(8)} < 0.5 && {_w('has_est')} < 0.5) ? 1.0 : 0.0;",
        f"any_init = fmax(any_init, {_w('rinit')});"])


def _adopt_first() -> str:
    """C: the running filter = the replayed start, where the filter started now."""
    src = _ws("zr", 5) + _ws("Pr", N_P) + _ws("Mr", 7) + ["1.0"]
    dst = _ws("z", 5) + _ws("P", N_P) + _ws("M", 7) + [_w("has_est")]
    return "\n".join(f"{t} = ({_w('rinit')} > 0.5) ? {v} : {t};"
                      for t, v in zip(dst, src, strict=True))


def _frame_estimate() -> str:
    """C: the ideal / differentiate estimate of frame ``slot_f`` into ``z`` (not if lost)."""
    pose = [_frame(0), _frame(1), _frame(2)]
    zd = [f"fd{j}" for j in range(5)]
    diff = _block(_dense(differentiated_state()),
                  [pose, [_w("pv0"), _w("pv1"), _w("pv2")],
                   [f"(e_tick - {_w('pv_tick')}) * {_DT[0]}"], [_w("has_prev")]], [zd],
                  "fda")
    truth = [_frame(3 + j) for j in range(5)]
    lines = ["double " + ", ".join(zd) + ";", diff,
             f"const double fresh = ({_frame(8)} > 0.5) ? 0.0 : 1.0;"]
    for j in range(5):
        lines.append(f"{_w(f'z{j}')} = (fresh > 0.5) ? ((differentiate) ? {zd[j]} : "
                     f"{truth[j]}) : {_w(f'z{j}')};")
        lines.append(f"{_w(f'et{j}')} = (fresh > 0.5) ? {truth[j]} : {_w(f'et{j}')};")
    for j in range(3):
        lines.append(f"{_w(f'pv{j}')} = (fresh > 0.5) ? {pose[j]} : {_w(f'pv{j}')};")
    for name, value in (("pv_tick", "e_tick"), ("has_prev", "1.0"), ("has_est", "1.0"),
                        ("est_row", "e_tick")):
        lines.append(f"{_w(name)} = (fresh > 0.5) ? {value} : {_w(name)};")
    lines.append(f"{_w('lag_init')} = fresh;  /* this frame's estimate is replayed */")
    return "\n".join(lines)


def _errors_body() -> str:
    truth = [f"truth[{j} * n + i]" for j in range(5)]
    return _block(_dense(estimate_errors()), [_ws("z", 5), truth],
                  [["est_pos2"], ["est_head2"], ["est_speed2"]], "ee")


@cache
def _templates() -> jinja2.Environment:
    """The Jinja2 environment of the kernel's C templates (``wmr_opt/sim/templates``).

    Nothing is escaped (the output is C); an undefined field is an error, never an empty
    string.
    """
    return jinja2.Environment(  # noqa: S701 - C source, not HTML
        loader=jinja2.PackageLoader("wmr_opt.sim", "templates"), autoescape=False,
        undefined=jinja2.StrictUndefined, keep_trailing_newline=True, trim_blocks=True,
        lstrip_blocks=True)


def c_source(accel_estimate: str, blend: bool = True, arrival: bool = True,
             blend_always: bool = False) -> str:
    """The camera kernel's C source for one law variant (see :func:`compiled_camera_kernel`)."""
    acc_rows = [f"acc[{j} * n + i]" for j in range(len(ACCUMULATORS))]
    acc = dict(zip(accumulator_names(ACCUMULATORS), acc_rows, strict=True))
    acc_body = "\n".join(emit_update(
        ACCUMULATORS, acc_rows, list(SIGNAL_NAMES),
        [acc_rows[j] for j in updated_rows(ACCUMULATORS)], "c", "m"))
    channels = ("q[i]", "q[n + i]", "q[2 * n + i]", "q[3 * n + i]", "q[4 * n + i]", "tau1",
                "tau2", "s1", "s2", "pn", "err",
                *(f"((has > 0.5) ? {z} : NAN)" for z in _ws("z", 5)))
    trace_body = "\n".join(f"trace[(k * {len(TRACE_NAMES)} + {j}) * n + i] = {value};"
                           for j, value in enumerate(channels))
    fields = {
        "variant": control_law(accel_estimate, blend, arrival, blend_always).name(),
        "c_trig": C_TRIG, "options": CAMERA_OPTIONS, "estimator_kinds": list(EstimatorKind),
        "state_rows": len(STATE_ROWS), "frame_width": FRAME_WIDTH, "n_ref": N_REF,
        "thR": _w("thR"), "thL": _w("thL"), "wheel_k": _w("wheel_k"),
        "tick_u1": _tick(0, "slot_n"), "tick_u2": _tick(1, "slot_n"),
        "tick_v": _tick(2, "slot_n"), "tick_w": _tick(3, "slot_n"),
        "propagate_now": _propagate_current("slot_k", f"{_w('has_est')} > 0.5", "pn_", True),
        "propagate_current_mean": _propagate_current("slot_k", f"{_w('has_est')} > 0.5", "pc_",
                                                     False),
        "propagate_now_mean": _propagate("z", "P", "slot_k", f"{_w('has_est')} > 0.5", "pm_",
                                         False),
        "nominal_now": _nominal("z", "slot_k", f"{_w('has_est')} > 0.5", "nn_"),
        "propagate_now_terms": _propagate("z", "P", "slot_k", f"{_w('has_est')} > 0.5", "pt_",
                                          True, True),
        "encoder_pair": clones.encoder_pair(), "encoder_step": clones.encoder_step(),
        "take_clone": clones.take_clone(), "take_pair": clones.take_pair(),
        "camera_update": clones.camera_update(_RPOS, _RHEAD[0]),
        "camera_pair": clones.camera_pair(), "camera_later": clones.camera_later(),
        "init_first": _init_first(), "adopt_first": _adopt_first(),
        "tick_width": TICK_WIDTH,
        "propagate_replay": _propagate("zr", "Pr", "slot_j", f"{_w('rinit')} > 0.5", "pr_",
                                       True),
        "propagate_replay_mean": _propagate("zr", "Pr", "slot_j", f"{_w('rinit')} > 0.5",
                                            "qm_", False),
        "fuse_now": _camera_fuse("z", "P", "lag_init", "fn_"),
        "has_est": _w("has_est"), "lag_init": _w("lag_init"), "est_row": _w("est_row"),
        "frame_estimate": _frame_estimate(),
        "nominal_replay": _nominal("z", "slot_j", f"{_w('lag_init')} > 0.5", "nr_"),
        "law_function": law_function(accel_estimate, blend, arrival,
                                     blend_always=blend_always),
        "law_rows_function": law_function(
            accel_estimate, blend, arrival, "wmr_law_rows",
            [f"r[{N_REF} * (int64_t)x[{STATE_ROWS.index('est_row')} * n + i] + {j}]"
             for j in range(N_REF)], blend_always),
        "law_outputs": LAW_OUTPUTS, "errors_body": _errors_body(),
        "step_function": step_function(acc["alive"]), "substep_call": SUBSTEP_CALL,
        "v_last": _w("v_last"), "w_last": _w("w_last"), "err_row": _w("err"),
        "has_row": _w("has"), "zero_row": STATE_ROWS.index("zero"),
        "et_row": STATE_ROWS.index("et0"),
        "alive": acc["alive"], "diverged_at": acc["diverged_at_s"],
        "last_not_arrived": acc["last_not_arrived_s"], "arrived_last": acc["arrived_last"],
        "trace_body": trace_body, "acc_body": acc_body,
        **{f"frame{c}": _frame(c) for c in range(FRAME_WIDTH)},
    }
    fields["tick_checks"] = string.Template(TICK_CHECKS).substitute(fields)
    return _templates().get_template("camera_kernel.c.j2").render(fields)


@cache
def compiled_camera_kernel(accel_estimate: str, blend: bool = True, arrival: bool = True,
                           blend_always: bool = False) -> CompiledKernel | None:
    """Compile (or load from the cache) the camera kernel; None without a C compiler.

    ``blend``, ``arrival`` and ``blend_always`` select the law variant
    (:func:`~wmr_opt.control.smc.control_law`).
    """
    source = c_source(accel_estimate, blend, arrival, blend_always)
    variant = control_law(accel_estimate, blend, arrival, blend_always).name()
    dp = ctypes.POINTER(ctypes.c_double)
    argtypes = [ctypes.c_int64, ctypes.c_int64, ctypes.c_int64, ctypes.c_double,
                *([dp] * 15)]
    return build_kernel(source, f"wmr_camera_{variant}", "wmr_simulate_camera", argtypes)
