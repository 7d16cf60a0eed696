"""The estimators of the camera loop in NumPy, behind one :class:`Estimator` interface.

A readable reference of what the simulator's camera kernel computes
(:mod:`wmr_opt.sim.camera_kernel`, docs/camera_loop.md §2): every formula is a CasADi
function of :mod:`wmr_opt.control.estimator`, evaluated numerically over the samples
(:func:`evaluate`); this module holds only the bookkeeping (which function, when, for which
samples). Arrays are ``(rows, n)``: one column per sample.

At every tick ``k`` of a run the loop calls, in this order, :meth:`Estimator.tick`
(``k > 0``: the estimate carried over the last period), :meth:`Estimator.expose` (a frame
exposed now), :meth:`Estimator.arrive` (a frame arriving now) and
:meth:`Estimator.estimate` (what the law sees).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import cache
from typing import Protocol

import casadi as ca
import numpy as np

from wmr_opt.control.estimator import (
    A_ENTRIES,
    N_P,
    EstimatorKind,
    clone_camera_later,
    clone_camera_pair,
    clone_camera_update,
    clone_encoder_pair,
    clone_encoder_step,
    clone_take,
    clone_take_pair,
    differentiated_state,
    ekf_camera_update,
    ekf_covariance_step,
    ekf_covariance_step_euler,
    ekf_encoder_terms,
    ekf_encoder_update,
    ekf_initial,
    ekf_mean_step,
    nominal_step,
)


@cache
def _mapped(fn: ca.Function, n: int) -> ca.Function:
    return fn.map(n)


def evaluate(fn: ca.Function, n: int, *args: object) -> list[np.ndarray]:
    """Evaluate CasADi function ``fn`` for ``n`` samples at once.

    Parameters
    ----------
    fn : casadi.Function
        A function of column vectors.
    n : int
        Samples.
    *args : array_like
        One per input of ``fn``: shape ``(rows, n)`` (a per-sample scalar as ``(1, n)``), or
        ``(rows,)`` / a scalar shared by every sample.

    Returns
    -------
    list of numpy.ndarray
        One ``(rows, n)`` array per output.
    """
    ins = []
    for j, value in enumerate(args):
        arr = np.asarray(value, dtype=float)
        if arr.ndim < 2:
            arr = arr.reshape(-1, 1)
        ins.append(np.ascontiguousarray(np.broadcast_to(arr, (fn.size1_in(j), n))))
    outs = _mapped(fn, n)(*ins)
    outs = outs if isinstance(outs, tuple | list) else [outs]
    return [np.array(o, dtype=float).reshape(-1, n) for o in outs]


def _where(mask: np.ndarray, new: np.ndarray, old: np.ndarray) -> np.ndarray:
    """``new`` where ``mask`` (one flag per sample), else ``old``."""
    return np.where(mask[None, :], new, old)


@dataclass(frozen=True)
class EstimatorSettings:
    """What the estimators need to know beyond their inputs.

    Attributes
    ----------
    kind : EstimatorKind
        The estimator.
    predict : bool
        Carry the estimate over the latency (docs/camera_loop.md, "Prediction").
    dt_s : float
        The control period, one tick [s].
    beta_hat : numpy.ndarray
        ``(2, n)``: the nominal model's ``1/b1, 1/b2`` per sample.
    position_var_m2, heading_var_rad2 : float
        EKF: the camera noise it assumes [m^2, rad^2].
    prior_std : tuple of float
        EKF: prior standard deviations of ``v``, ``w`` at its first frame [m/s, rad/s].
    process_noise : tuple of float
        EKF: ``(q_a, q_w)`` (:func:`~wmr_opt.control.estimator.ekf_covariance_step`).
    encoder_var : tuple of float
        EKF: variances of the encoder speeds ``v``, ``w``.
    filter_period : int
        EKF: ticks per covariance step and encoder update.
    counts_per_rev : float
        Encoder counts per wheel revolution (0: no encoders).
    r_hat_m, b_hat_m : float
        Nominal wheel radius and half-track the encoder speeds are computed with [m].
    """

    kind: EstimatorKind
    predict: bool
    dt_s: float
    beta_hat: np.ndarray
    position_var_m2: float
    heading_var_rad2: float
    prior_std: tuple[float, float]
    process_noise: tuple[float, float]
    encoder_var: tuple[float, float]
    filter_period: int
    counts_per_rev: float
    r_hat_m: float
    b_hat_m: float

    @property
    def rpos(self) -> list[float]:
        """The assumed camera position covariance ``(xx, xy, yy)``: isotropic [m^2]."""
        return [self.position_var_m2, 0.0, self.position_var_m2]

    @property
    def encoder_gate(self) -> float:
        """1 where the robot has encoders (the EKF's encoder update applies), else 0."""
        return 1.0 if self.counts_per_rev > 0.5 else 0.0


@dataclass
class TickInputs:
    """The inputs of past ticks the estimators read back.

    Attributes
    ----------
    u : list of numpy.ndarray
        ``u[k]``, ``(2, n)``: the torque ``(u1, u2)`` applied over the period that ends at
        tick ``k`` [N m] (0 at tick 0).
    counts : list of numpy.ndarray
        ``counts[k]``, ``(2, n)``: the encoders' cumulative counts (right, left) read at
        tick ``k`` (0 at tick 0).
    """

    u: list[np.ndarray]
    counts: list[np.ndarray]

    def encoder_speeds(self, k: int, settings: EstimatorSettings) -> np.ndarray:
        """The speeds ``(v, w)`` from the count increments over the filter period ending at ``k``.

        docs/camera_loop.md §3: ``v = r pi (dR + dL) / (N T_f)``,
        ``w = r pi (dR - dL) / (N b T_f)`` with the nominal ``r``, ``b``; zeros without
        encoders.
        """
        s = settings
        if s.encoder_gate < 0.5:
            return np.zeros_like(self.counts[k])
        scale = s.r_hat_m * math.pi / (s.counts_per_rev * s.filter_period * s.dt_s)
        d_r, d_l = self.counts[k] - self.counts[k - s.filter_period]
        return np.stack([scale * (d_r + d_l), scale * (d_r - d_l) / s.b_hat_m])


@dataclass(frozen=True)
class Frame:
    """One camera frame, as drawn at its exposure.

    Attributes
    ----------
    index : int
        The frame's number in the run.
    exposure_tick : int
        The tick it was exposed at.
    pose : numpy.ndarray
        ``(3, n)``: the measured ``x, y, phi`` [m, m, rad].
    truth : numpy.ndarray
        ``(5, n)``: the true state at the exposure.
    lost : numpy.ndarray
        ``(n,)`` bool: lost at its exposure.
    """

    index: int
    exposure_tick: int
    pose: np.ndarray
    truth: np.ndarray
    lost: np.ndarray


@dataclass(frozen=True)
class Estimate:
    """What the law is given.

    Attributes
    ----------
    z : numpy.ndarray
        ``(5, n)``: the estimate ``x, y, phi, v, w``.
    has : numpy.ndarray
        ``(n,)`` bool: an estimate exists (a first frame has arrived).
    row : numpy.ndarray or None
        ``(n,)``: the tick the estimate describes, whose reference the law takes; None:
        now.
    truth : numpy.ndarray or None
        ``(5, n)``: the true state at that tick (for the estimate's errors); None: now.
    """

    z: np.ndarray
    has: np.ndarray
    row: np.ndarray | None
    truth: np.ndarray | None


class Estimator(Protocol):
    """The camera loop's estimator, driven tick by tick (module docstring)."""

    def tick(self, k: int, inputs: TickInputs) -> None:
        """Carry the estimate from tick ``k - 1`` to ``k`` with the inputs of tick ``k``."""

    def expose(self, frame: Frame, k: int) -> None:
        """A frame is exposed at tick ``k`` (after :meth:`tick`)."""

    def arrive(self, frame: Frame, k: int, inputs: TickInputs) -> None:
        """Frame ``frame`` reaches the estimator at tick ``k``."""

    def estimate(self) -> Estimate:
        """The estimate the law takes at the current tick."""


@dataclass
class FrameEstimator:
    """``"ideal"`` and ``"differentiate"``: each frame's state, held or carried by the model.

    ``"ideal"`` takes the true state at the exposure, ``"differentiate"`` the measured pose
    with finite-difference speeds (:func:`~wmr_opt.control.estimator.differentiated_state`);
    with ``predict`` the estimate is carried to now, and on every tick, by the nominal
    model (:func:`~wmr_opt.control.estimator.nominal_step`), else it describes its
    exposure.

    Parameters
    ----------
    settings : EstimatorSettings
        The estimator's settings.
    n : int
        Samples.
    """

    settings: EstimatorSettings
    n: int
    z: np.ndarray = field(init=False)
    has: np.ndarray = field(init=False)
    row: np.ndarray = field(init=False)
    truth: np.ndarray = field(init=False)
    previous_pose: np.ndarray = field(init=False)
    previous_tick: np.ndarray = field(init=False)
    has_previous: np.ndarray = field(init=False)

    def __post_init__(self) -> None:
        n = self.n
        self.z, self.truth = np.zeros((5, n)), np.zeros((5, n))
        self.has, self.has_previous = np.zeros(n, bool), np.zeros(n, bool)
        self.row, self.previous_tick = np.zeros(n, np.int64), np.zeros(n)
        self.previous_pose = np.zeros((3, n))

    def _step(self, mask: np.ndarray, u: np.ndarray) -> None:
        s = self.settings
        (z_new,) = evaluate(nominal_step(), self.n, self.z, u, s.beta_hat, s.dt_s)
        self.z = _where(mask, z_new, self.z)

    def tick(self, k: int, inputs: TickInputs) -> None:
        """With ``predict``: one nominal step with the torque of the last period."""
        if self.settings.predict:
            self._step(self.has, inputs.u[k])

    def expose(self, frame: Frame, k: int) -> None:
        """Nothing: a frame counts at its arrival."""

    def arrive(self, frame: Frame, k: int, inputs: TickInputs) -> None:
        """The frame's estimate (not if lost), then carried to now with ``predict``."""
        s, fresh = self.settings, ~frame.lost
        e = frame.exposure_tick
        if s.kind == EstimatorKind.DIFFERENTIATE:
            (state,) = evaluate(differentiated_state(), self.n, frame.pose, self.previous_pose,
                                ((e - self.previous_tick) * s.dt_s)[None, :],
                                self.has_previous[None, :])
        else:
            state = frame.truth
        self.z = _where(fresh, state, self.z)
        self.truth = _where(fresh, frame.truth, self.truth)
        self.previous_pose = _where(fresh, frame.pose, self.previous_pose)
        self.previous_tick = np.where(fresh, e, self.previous_tick)
        self.row = np.where(fresh, e, self.row)
        self.has_previous |= fresh
        self.has |= fresh
        if s.predict:
            for j in range(e + 1, k + 1):
                self._step(fresh, inputs.u[j])

    def estimate(self) -> Estimate:
        """Without ``predict`` the estimate describes its frame's exposure."""
        if self.settings.predict:
            return Estimate(self.z, self.has, None, None)
        return Estimate(self.z, self.has, self.row, self.truth)


@dataclass
class _Clone:
    """A frame in flight's clone (docs/camera_loop.md, "Prediction over the latency")."""

    pose: np.ndarray      # (3, n) c
    cov: np.ndarray       # (6, n) Pe
    cross: np.ndarray     # (15, n) C = Cov(z, c), row-major
    valid: np.ndarray     # (n,) the filter had started at the exposure


@dataclass
class KalmanEstimator:
    """``"ekf"``: the extended Kalman filter, without or with its clones (``predict``).

    Without ``predict`` (or without latency) a frame is fused as if current, with the Euler
    covariance step and the averaged update arithmetic
    (:func:`~wmr_opt.control.estimator.ekf_covariance_step_euler`,
    ``ekf_camera_update(True)``); with it, at its exposure through its clone.

    Parameters
    ----------
    settings : EstimatorSettings
        The filter's settings.
    n : int
        Samples.
    """

    settings: EstimatorSettings
    n: int
    z: np.ndarray = field(init=False)
    P: np.ndarray = field(init=False)
    M: np.ndarray = field(init=False)
    has: np.ndarray = field(init=False)
    clones: dict[int, _Clone] = field(init=False)
    pairs: dict[tuple[int, int], np.ndarray] = field(init=False)
    in_flight: list[int] = field(init=False)

    def __post_init__(self) -> None:
        n = self.n
        self.z, self.P, self.M = np.zeros((5, n)), np.zeros((N_P, n)), np.zeros((7, n))
        self.has = np.zeros(n, bool)
        self.clones, self.pairs, self.in_flight = {}, {}, []

    # -- the running filter ------------------------------------------------------------
    def _propagate(self, z: np.ndarray, P: np.ndarray, M: np.ndarray, mask: np.ndarray,
                   k: int, inputs: TickInputs, terms: bool = False
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[np.ndarray] | None]:
        """The filter one tick on (masked); at a filter tick its covariance and encoders.

        Returns the new ``z``, ``P``, ``M`` and, with ``terms``, what the clones take from
        the encoder update: ``(a, K, Sinv, nu)``.
        """
        s, n = self.settings, self.n
        u = inputs.u[k]
        filter_tick = k % s.filter_period == 0
        if not s.predict:
            (zt,) = evaluate(nominal_step(), n, z, u, s.beta_hat, s.dt_s)
            if not filter_tick:
                return _where(mask, zt, z), P, M, None
            h = s.filter_period * s.dt_s
            (pt,) = evaluate(ekf_covariance_step_euler(), n, zt, P, s.process_noise, h)
            ze, pe = evaluate(ekf_encoder_update(True), n, zt, pt,
                              inputs.encoder_speeds(k, s), s.encoder_var, s.encoder_gate)
            return _where(mask, ze, z), _where(mask, pe, P), M, None
        zt, mt = evaluate(ekf_mean_step(), n, z, M, u, s.beta_hat, s.dt_s)
        if not filter_tick:
            return _where(mask, zt, z), P, _where(mask, mt, M), None
        h = s.filter_period * s.dt_s
        (pt,) = evaluate(ekf_covariance_step(), n, mt, P, s.process_noise, h)
        meas = inputs.encoder_speeds(k, s)
        ze, pe = evaluate(ekf_encoder_update(), n, zt, pt, meas, s.encoder_var, s.encoder_gate)
        gains = None
        if terms:
            gains = [mt, *evaluate(ekf_encoder_terms(), n, zt, pt, meas, s.encoder_var,
                                   s.encoder_gate)]
        return (_where(mask, ze, z), _where(mask, pe, P), _where(mask, np.zeros_like(M), M),
                gains)

    def tick(self, k: int, inputs: TickInputs) -> None:
        """The filter one tick on; at a filter tick the clones follow its encoder update."""
        self.z, self.P, self.M, gains = self._propagate(self.z, self.P, self.M, self.has, k,
                                                        inputs, terms=True)
        if gains is None:
            return
        a, gain, sinv, nu = gains
        flight = self.in_flight
        for i, fa in enumerate(flight):  # the pairs first: they read the clones before
            for fb in flight[i + 1:]:
                (self.pairs[fa, fb],) = evaluate(
                    clone_encoder_pair(), self.n, self.pairs[fa, fb], self.clones[fa].cross,
                    self.clones[fb].cross, sinv)
        for fa in flight:
            c = self.clones[fa]
            c.cross, c.pose, c.cov = evaluate(clone_encoder_step(), self.n, c.cross, c.pose,
                                              c.cov, a, gain, sinv, nu)

    def expose(self, frame: Frame, k: int) -> None:
        """With ``predict``: a clone of the filter's pose now, and its pairs."""
        if not self.settings.predict:
            return
        cov, cross = evaluate(clone_take(), self.n, self.P, self.M)
        f = frame.index
        for fa in self.in_flight:
            (self.pairs[fa, f],) = evaluate(clone_take_pair(), self.n, self.clones[fa].cross,
                                            self.M)
        self.clones[f] = _Clone(self.z[:3].copy(), cov, cross, self.has.copy())
        self.in_flight.append(f)

    def arrive(self, frame: Frame, k: int, inputs: TickInputs) -> None:
        """The camera update (or the filter's start) with the arriving frame."""
        s, n = self.settings, self.n
        if not s.predict:
            zc, pc = evaluate(ekf_camera_update(True), n, self.z, self.P, frame.pose, s.rpos,
                              s.heading_var_rad2, 1.0)
            zi, pi = evaluate(ekf_initial(), n, frame.pose, s.rpos, s.heading_var_rad2,
                              s.prior_std)
            fresh = ~frame.lost
            self.z = _where(fresh, _where(self.has, zc, zi), self.z)
            self.P = _where(fresh, _where(self.has, pc, pi), self.P)
            self.has = self.has | fresh
            return
        f = frame.index
        clone = self.clones.pop(f)
        self.in_flight.remove(f)
        later = [g for g in self.in_flight if g > f]
        zc, pc, kz, sinv, nu = evaluate(clone_camera_update(), n, self.z, self.P, clone.cross,
                                        clone.pose, clone.cov, frame.pose, s.rpos,
                                        s.heading_var_rad2, self.M)
        fused = ~frame.lost & clone.valid & self.has
        self.z, self.P = _where(fused, zc, self.z), _where(fused, pc, self.P)
        for i, ga in enumerate(later):
            for gb in later[i + 1:]:
                (d,) = evaluate(clone_camera_pair(), n, self.pairs[ga, gb], self.pairs[f, ga],
                                self.pairs[f, gb], sinv)
                mask = fused & self.clones[ga].valid & self.clones[gb].valid
                self.pairs[ga, gb] = _where(mask, d, self.pairs[ga, gb])
        for ga in later:
            c = self.clones[ga]
            cp, ce, cc = evaluate(clone_camera_later(), n, c.pose, c.cov, c.cross,
                                  self.pairs[f, ga], kz, sinv, nu)
            mask = fused & c.valid
            c.pose, c.cov, c.cross = _where(mask, cp, c.pose), _where(mask, ce, c.cov), \
                _where(mask, cc, c.cross)
        self.pairs = {key: d for key, d in self.pairs.items() if f not in key}
        self._start(frame, k, inputs)

    def _start(self, frame: Frame, k: int, inputs: TickInputs) -> None:
        """A filter that starts with this frame: at its exposure, replayed to now."""
        s, n = self.settings, self.n
        start = ~frame.lost & ~self.has
        if not start.any():
            return
        z, P = evaluate(ekf_initial(), n, frame.pose, s.rpos, s.heading_var_rad2, s.prior_std)
        M = np.zeros((len(A_ENTRIES), n))
        for j in range(frame.exposure_tick + 1, k + 1):
            z, P, M, _ = self._propagate(z, P, M, start, j, inputs)
        self.z, self.P, self.M = (_where(start, z, self.z), _where(start, P, self.P),
                                  _where(start, M, self.M))
        self.has = self.has | start

    def estimate(self) -> Estimate:
        """The filter's estimate now."""
        return Estimate(self.z, self.has, None, None)


def make_estimator(settings: EstimatorSettings, n: int) -> Estimator:
    """The estimator of ``settings.kind`` for ``n`` samples."""
    if settings.kind == EstimatorKind.EKF:
        return KalmanEstimator(settings, n)
    return FrameEstimator(settings, n)
