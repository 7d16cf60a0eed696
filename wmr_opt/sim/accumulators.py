"""The per-sample accumulators of the batch kernel, declared once for both back ends.

At every control instant the kernel updates, for each sample, a fixed set of running
values (sums, counts, maxima, last times...) from which :mod:`wmr_opt.sim.metrics` later
computes the metrics. Each :class:`Accumulator` here has a name, a start value and its
update as a CasADi SX expression of the accumulators' previous values and the signals of
the instant (:data:`SIGNAL_NAMES`). :func:`update_function` turns the declaration into one
CasADi function whose instruction list :func:`wmr_opt.sim.codegen.emit` translates into
the C kernel's loop body and into a NumPy function, so both back ends compute the same
formulas from the same entry. Updates are simultaneous: every update sees the values of
the previous instant, whatever the order of the entries.

Four accumulators have no update here: the kernel's divergence check sets ``alive`` and
``diverged_at_s`` before the updates run, and the kernel sets ``last_not_arrived_s`` and
``arrived_last`` from the law's arrival flag (docs/equations.md §6; see
:mod:`wmr_opt.sim.kernel`).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from functools import cache

import casadi as ca
import numpy as np

from wmr_opt.sim.codegen import emit

#: Signals of one control instant, as the accumulator updates see them.
SIGNAL_NAMES = ("t", "err", "tau1", "tau2", "s1", "s2", "pn", "sat", "live", "after",
                "est_pos2", "est_head2", "est_speed2", "est_after", "dropped")
SIGNAL_DESCRIPTIONS = {
    "t": "time of the control instant [s]",
    "err": "position error |(x, y) - (x_r, y_r)| [m]",
    "tau1": "applied torque of the right wheel (0 once stopped) [N m]",
    "tau2": "applied torque of the left wheel (0 once stopped) [N m]",
    "s1": "speed sliding surface [m/s]",
    "s2": "heading sliding surface [rad/s]",
    "pn": "norm of the commanded velocity p [m/s]",
    "sat": "1 when a wheel torque is at its limit, else 0",
    "live": "1 while the sample runs, 0 from its divergence on",
    "after": "live, inside the RMS window (t >= rms_after_s), else 0",
    "est_pos2": "squared position error of the law's state estimate [m^2]",
    "est_head2": "squared (wrapped) heading error of the estimate [rad^2]",
    "est_speed2": "squared forward-speed error of the estimate [m^2/s^2]",
    "est_after": "after, while the law has an estimate (a frame has arrived), else 0",
    "dropped": "1 at the exposure of a frame that is lost, else 0",
}

Update = Callable[[Mapping[str, ca.SX], Mapping[str, ca.SX]], ca.SX]


@dataclass(frozen=True)
class Accumulator:
    """One per-sample running value of the kernel.

    Attributes
    ----------
    name : str
        Row name in the accumulator array (units in the name where it has one).
    start : float
        Value before the first control instant.
    update : callable or None
        ``update(a, s) -> SX``: the new value from ``a`` (name -> previous value of every
        accumulator) and ``s`` (name -> signal of :data:`SIGNAL_NAMES`), as CasADi SX
        expressions. None for the kernel-managed ``alive`` and ``diverged_at_s``.
    description : str
        What the value is.
    """

    name: str
    start: float
    update: Update | None
    description: str = ""


def _last_above(name: str, threshold_m: float) -> Update:
    return lambda a, s: ca.if_else(s["live"] * s["err"] > threshold_m, s["t"], a[name])


def _switches(surface: str) -> Update:
    return lambda a, s: a[f"{surface}_switches"] + (
        s["live"] * ca.sign(s[surface]) * a[f"prev_sign_{surface}"] < 0.0)


def _prev_sign(surface: str) -> Update:
    def update(a: Mapping[str, ca.SX], s: Mapping[str, ca.SX]) -> ca.SX:
        sg = s["live"] * ca.sign(s[surface])
        return ca.if_else(sg != 0.0, sg, a[f"prev_sign_{surface}"])

    return update


def _hold_while_live(name: str, value: Update) -> Update:
    return lambda a, s: ca.if_else(s["live"] > 0.5, value(a, s), a[name])


#: The accumulators, in the row order of the kernel's accumulator array.
ACCUMULATORS: tuple[Accumulator, ...] = (
    Accumulator("last_above_1mm_s", -1.0, _last_above("last_above_1mm_s", 1e-3),
                "last instant with an error above 1 mm [s] (-1: none)"),
    Accumulator("last_above_1cm_s", -1.0, _last_above("last_above_1cm_s", 1e-2),
                "last instant with an error above 1 cm [s] (-1: none)"),
    Accumulator("sum_sq_err_after", 0.0,
                lambda a, s: a["sum_sq_err_after"] + s["after"] * s["err"] * s["err"],
                "sum of squared errors in the RMS window [m^2]"),
    Accumulator("count_after", 0.0, lambda a, s: a["count_after"] + s["after"],
                "control instants in the RMS window"),
    Accumulator("max_err_after_m", 0.0,
                lambda a, s: ca.fmax(a["max_err_after_m"], s["after"] * s["err"]),
                "largest error in the RMS window [m]"),
    Accumulator("peak_torque_Nm", 0.0,
                lambda a, s: ca.fmax(a["peak_torque_Nm"],
                                     ca.fmax(ca.fabs(s["tau1"]), ca.fabs(s["tau2"]))),
                "largest |wheel torque| [N m]"),
    Accumulator("sum_sq_torque", 0.0,
                lambda a, s: a["sum_sq_torque"] + s["live"] * 0.5 * (
                    s["tau1"] * s["tau1"] + s["tau2"] * s["tau2"]),
                "sum of the mean squared wheel torque [N^2 m^2]"),
    Accumulator("count_all", 0.0, lambda a, s: a["count_all"] + s["live"],
                "control instants while live"),
    Accumulator("saturated_count", 0.0,
                lambda a, s: a["saturated_count"] + s["live"] * s["sat"],
                "control instants with a torque at its limit"),
    Accumulator("s1_switches", 0.0, _switches("s1"), "sign changes of s1"),
    Accumulator("s2_switches", 0.0, _switches("s2"), "sign changes of s2"),
    Accumulator("prev_sign_s1", 0.0, _prev_sign("s1"), "last non-zero sign of s1"),
    Accumulator("prev_sign_s2", 0.0, _prev_sign("s2"), "last non-zero sign of s2"),
    Accumulator("torque_variation_Nm", 0.0,
                lambda a, s: a["torque_variation_Nm"] + a["has_prev"] * s["live"] * (
                    ca.fabs(s["tau1"] - a["prev_tau1"]) + ca.fabs(s["tau2"] - a["prev_tau2"])),
                "total variation of the wheel torques [N m]"),
    Accumulator("prev_tau1", 0.0, _hold_while_live("prev_tau1", lambda a, s: s["tau1"]),
                "last applied right-wheel torque [N m]"),
    Accumulator("prev_tau2", 0.0, _hold_while_live("prev_tau2", lambda a, s: s["tau2"]),
                "last applied left-wheel torque [N m]"),
    Accumulator("min_p_mps", np.inf,
                _hold_while_live("min_p_mps", lambda a, s: ca.fmin(a["min_p_mps"], s["pn"])),
                "smallest |p| while live [m/s]"),
    Accumulator("alive", 1.0, None, "1 until the sample diverges, then 0 (kernel-managed)"),
    Accumulator("diverged_at_s", np.inf, None,
                "time of divergence [s] (inf: none; kernel-managed)"),
    Accumulator("last_err_m", 0.0, _hold_while_live("last_err_m", lambda a, s: s["err"]),
                "error at the last live instant [m]"),
    Accumulator("last_not_arrived_s", -1.0, None,
                "last live instant outside the arrival mode of the law [s] (-1: none; "
                "kernel-managed)"),
    Accumulator("arrived_last", 0.0, None,
                "1 when the law was in its arrival mode at the last live instant "
                "(kernel-managed)"),
    Accumulator("has_prev", 0.0, _hold_while_live("has_prev", lambda a, s: 1.0),
                "1 once a torque was applied (prev_tau* are valid)"),
    Accumulator("sum_sq_est_pos", 0.0,
                lambda a, s: a["sum_sq_est_pos"] + s["est_after"] * s["est_pos2"],
                "sum of squared estimate position errors in the RMS window [m^2]"),
    Accumulator("sum_sq_est_head", 0.0,
                lambda a, s: a["sum_sq_est_head"] + s["est_after"] * s["est_head2"],
                "sum of squared estimate heading errors in the RMS window [rad^2]"),
    Accumulator("sum_sq_est_speed", 0.0,
                lambda a, s: a["sum_sq_est_speed"] + s["est_after"] * s["est_speed2"],
                "sum of squared estimate speed errors in the RMS window [m^2/s^2]"),
    Accumulator("count_est_after", 0.0, lambda a, s: a["count_est_after"] + s["est_after"],
                "control instants in the RMS window with an estimate"),
    Accumulator("frames_dropped", 0.0,
                lambda a, s: a["frames_dropped"] + s["live"] * s["dropped"],
                "camera frames lost while live"),
)


def accumulator_names(accumulators: Sequence[Accumulator] = ACCUMULATORS) -> tuple[str, ...]:
    """The row names of the accumulator array, in order."""
    return tuple(acc.name for acc in accumulators)


def updated(accumulators: Sequence[Accumulator] = ACCUMULATORS) -> tuple[int, ...]:
    """Rows of the accumulators that have an update (all but the kernel-managed ones)."""
    return tuple(j for j, acc in enumerate(accumulators) if acc.update is not None)


def start_values(n: int, accumulators: Sequence[Accumulator] = ACCUMULATORS) -> np.ndarray:
    """Accumulator array of shape ``(len(accumulators), n)`` filled with the start values."""
    return np.repeat(np.array([[acc.start] for acc in accumulators], dtype=float), n, axis=1)


@cache
def update_function(accumulators: tuple[Accumulator, ...] = ACCUMULATORS) -> ca.Function:
    """CasADi function ``next = U(acc, sig)`` of one control instant.

    Parameters
    ----------
    accumulators : tuple of Accumulator
        The declaration (default :data:`ACCUMULATORS`).

    Returns
    -------
    casadi.Function
        Inputs ``acc`` (one entry per accumulator, previous values) and ``sig``
        (:data:`SIGNAL_NAMES`); one output per updated accumulator (see :func:`updated`).
    """
    names = accumulator_names(accumulators)
    if len(set(names)) != len(names):
        raise ValueError(f"accumulators: expected unique names, got {names}")
    acc = ca.SX.sym("acc", len(accumulators))
    sig = ca.SX.sym("sig", len(SIGNAL_NAMES))
    a = {name: acc[j] for j, name in enumerate(names)}
    s = {name: sig[j] for j, name in enumerate(SIGNAL_NAMES)}
    outs = [ca.SX(accumulators[j].update(a, s)) for j in updated(accumulators)]
    # cse: updates that share a term (e.g. live * sign(s1)) compute it once
    return ca.Function("accumulator_update", [acc, sig], outs, ["acc", "sig"],
                       [names[j] for j in updated(accumulators)], {"cse": True})


def emit_update(accumulators: tuple[Accumulator, ...], acc_in: list[str], sig_in: list[str],
                acc_out: list[str], lang: str, prefix: str = "m") -> list[str]:
    """Straight-line code of one update (see :func:`wmr_opt.sim.codegen.emit`).

    Parameters
    ----------
    accumulators : tuple of Accumulator
        The declaration.
    acc_in : list of str
        Expression of each accumulator's previous value (one per accumulator).
    sig_in : list of str
        Expression of each signal of :data:`SIGNAL_NAMES`.
    acc_out : list of str
        Assignable target of each *updated* accumulator's new value (see :func:`updated`);
        it may be the storage ``acc_in`` reads (every read comes before the first write).
    lang : {"c", "numpy"}
        Target language.
    prefix : str
        Prefix of the work variables.

    Returns
    -------
    list of str
        Statements; for C the first declares the work variables.
    """
    fn = update_function(accumulators)
    if len(acc_out) != fn.n_out():
        raise ValueError(f"accumulator_update: expected {fn.n_out()} output targets, "
                         f"got {len(acc_out)}")
    return emit(fn, [acc_in, sig_in], [[t] for t in acc_out], lang, prefix, ssa=True)
