"""A grid speed profile made a smooth, rest-to-rest arc length ``s(t)``.

The grid optimum of :mod:`wmr_opt.planning.topp` is exactly a motion of constant
acceleration ``a_k`` on each interval: node times ``t_{k+1} = t_k + 2 ds / (v_k +
v_{k+1})`` with ``v_k = sqrt(b_k)``, and ``s(t)`` piecewise quadratic (C1; the
acceleration steps at the nodes). It is held at 0 before the start and at ``L`` after
the end.

**Smoothing.** ``s(t)`` is convolved in time with ``K = box(w1) * box(w2)`` (two
normalised boxes, a trapezoid on ``|u| <= h1 + h2``, ``h_i = w_i/2``): ``s~ = s * K``.
Then ``s~'' = a * K`` is C1 and ``s~'''`` is continuous (piecewise linear), ``s~''''``
exists piecewise, so ``x_r = x(s~(t))`` has the continuous third derivative the
sliding-mode law needs. The motion starts at rest (all derivatives 0) ``(w1 + w2)/2``
earlier and ends at rest as much later (the duration grows by ``w1 + w2``).

**Averages, in floating point too.** ``K`` is non-negative with unit mass, so the
smoothed position, speed and acceleration are weighted averages of the unsmoothed ones
and keep ``|v| <= max_speed`` and ``|a| <= max_accel``. They are evaluated as such
(:func:`_window_average`): the window is cut at the kernel's kinks and at the grid nodes,
and each piece's integral of ``s^(n)(t - u) K(u)`` (a polynomial of degree <= 3) is
Simpson's rule, exact; every weight is >= 0, the weights sum to 1 up to the rounding of
the sum, and every value lies between the piece's end values. The result is thus a true
average up to a few ``eps`` per term relative (:meth:`SmoothProfile.rounding`), whatever
the path's length or duration; the jerk and its derivative are the sums
``sum_k (a_k - a_k-1) K(t - t_k)`` and ``... K'(t - t_k)`` over the nodes in the window.
(A four-point difference of the global second primitive of ``s``, the closed form of the
same convolution, loses ``log10(L T / (w1 w2 v))`` digits to cancellation: ``2.8e-9``
relative in the lateral acceleration of a 50 s arc, ``1e-8`` on a 123 s one.)

**Limits after smoothing.** The limits that depend on the position along the path
(lateral acceleration, wheel speeds, wheel torques) and the jerk are checked on the
smoothed profile at every breakpoint of ``s~'''`` and between them; if any is exceeded,
the whole profile is slowed uniformly, ``s(t) -> s(t / lam)``: speeds scale with
``1/lam``, ``(s'', s'^2)`` with ``1/lam^2`` (so every torque's dynamic part does, while
the disturbance offset stays within the limit by construction), jerk with ``1/lam^3``.
``lam`` is the smallest factor that satisfies every checked limit, times
``1 + SCALE_MARGIN`` for the values between the checked instants; a profile within
``ROUNDING_SCALE`` of a limit (over or under: the grid optimum binds, and the check's
rounding must not decide) is slowed by ``1 + ROUNDING_SCALE`` only
(:func:`fitted_time_scale`), which costs 1e-9 of its duration.
"""

from __future__ import annotations

import numpy as np

from wmr_opt.errors import ConfigError

#: Width of each smoothing box without jerk bound [s].
SMOOTHING_S = 0.01
#: Relative margin on the uniform slow-down, for values between the checked instants.
SCALE_MARGIN = 1e-3
#: Excess [-] of the checked slow-down below which it is arithmetic, not the profile's
#: shape: the profile is then slowed by this much instead of ``SCALE_MARGIN`` (also when
#: it is under the limits by less, so that values evaluated anywhere, with their own
#: rounding, hold). It is >= 1e3 times :meth:`SmoothProfile.rounding` (~1e-13).
ROUNDING_SCALE = 1e-9
#: Window samples evaluated at once (memory of the averages).
_CHUNK = 1 << 18


def _kernel(u: np.ndarray, h: tuple[float, float]) -> np.ndarray:
    """The trapezoid ``K = box(2 h1) * box(2 h2)`` at ``u`` [s] (unit mass) [1/s]."""
    h1, h2 = h
    far, near = h1 + h2, abs(h1 - h2)
    return np.maximum(0.0, np.minimum(far - np.abs(u), far - near)) / (4.0 * h1 * h2)


def _kernel_slope(u: np.ndarray, h: tuple[float, float]) -> np.ndarray:
    """``dK/du`` [1/s^2]: ``-sign(u) / (w1 w2)`` on the ramps, 0 on the top and outside."""
    h1, h2 = h
    far, near = h1 + h2, abs(h1 - h2)
    ramp = (np.abs(u) > near) & (np.abs(u) < far)
    return np.where(ramp, -np.sign(u) / (4.0 * h1 * h2), 0.0)


class SmoothProfile:
    """Arc length against time: a smoothed, uniformly scaled grid profile.

    Parameters
    ----------
    s_m : numpy.ndarray
        Grid nodes [m], from 0 to the path length.
    b : numpy.ndarray
        ``s'^2`` at the nodes [m^2/s^2]; 0 at both ends, > 0 inside.
    widths_s : tuple of float
        Widths ``(w1, w2)`` of the smoothing boxes [s], each > 0.
    time_scale : float
        Uniform slow-down factor ``lam >= 1``.
    """

    def __init__(self, s_m: np.ndarray, b: np.ndarray, widths_s: tuple[float, float],
                 time_scale: float = 1.0) -> None:
        s = np.asarray(s_m, dtype=float)
        v = np.sqrt(np.maximum(np.asarray(b, dtype=float), 0.0))
        if np.any(v[1:-1] <= 0):
            raise ConfigError("timing: the speed profile stops inside the path")
        dt = 2.0 * np.diff(s) / (v[:-1] + v[1:])
        t = np.concatenate([[0.0], np.cumsum(dt)])
        a = np.diff(v) / dt
        w1, w2 = (float(w) for w in widths_s)
        if not (w1 > 0 and w2 > 0 and time_scale >= 1.0):
            raise ConfigError(f"timing: smoothing widths {widths_s} s must be > 0 and the "
                              f"time scale {time_scale} >= 1")
        self.length_m = float(s[-1])
        self.grid_duration_s = float(t[-1])
        self.node_t_s = t
        self.widths_s = (w1, w2)
        self.time_scale = float(time_scale)
        self._h = (0.5 * w1, 0.5 * w2)
        self._s, self._v, self._a, self._dt = s, v, a, dt
        self._jump = np.concatenate([a, [0.0]]) - np.concatenate([[0.0], a])  # at nodes
        reach = np.searchsorted(t, t + w1 + w2, side="right") - np.arange(t.size)
        self._max_nodes = int(reach.max())  # nodes in one window, at most

    @property
    def duration_s(self) -> float:
        """Total duration [s], from rest to rest."""
        return self.time_scale * (self.grid_duration_s + self.widths_s[0] + self.widths_s[1])

    def rounding(self) -> float:
        """Bound of the relative rounding of the evaluated averages [-].

        A sum of ``m`` non-negative terms, each a few operations, is within
        ``(m + 4) eps`` of the exact sum (relative); a window has at most
        ``nodes + 3`` pieces, each three Simpson terms. Times 4 for the products of the
        check (``sigma v``, ``kappa v^2``, the torque rows).
        """
        terms = 3 * (self._max_nodes + 3)
        return 4.0 * (terms + 4) * float(np.finfo(float).eps)

    def scaled(self, time_scale: float) -> SmoothProfile:
        """The same profile slowed by ``time_scale`` (>= 1) [-]."""
        out = object.__new__(SmoothProfile)
        out.__dict__.update(self.__dict__)
        out.time_scale = float(time_scale)
        return out

    def raw_time(self, t_s: np.ndarray) -> np.ndarray:
        """Time on the unscaled grid profile's clock [s] for profile times ``t_s`` [s]."""
        return np.asarray(t_s, dtype=float) / self.time_scale - sum(self._h)

    def _piece_values(self, k: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """``(s, s', s'')`` of the grid profile on piece ``k`` (-1 before, N after) at ``tau``.

        The offset into the piece is clipped to it, so each value lies between the
        piece's end values (up to the rounding of the polynomial).
        """
        n = self._a.size
        kk = np.clip(k, 0, n - 1)
        dt = self._dt[kk]
        delta = np.clip((tau - self.node_t_s[kk]) / dt, 0.0, 1.0) * dt
        a = self._a[kk]
        v = self._v[kk] + a * delta
        s = self._s[kk] + delta * (self._v[kk] + 0.5 * a * delta)
        outside = (k < 0) | (k >= n)
        s = np.where(k < 0, 0.0, np.where(k >= n, self.length_m, s))
        return np.stack([s, np.where(outside, 0.0, v), np.where(outside, 0.0, a)])

    def _window_nodes(self, raw: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Indices of the nodes strictly inside each window, and which are real."""
        t = self.node_t_s
        far = sum(self._h)
        lo = np.searchsorted(t, raw - far, side="right")
        count = np.searchsorted(t, raw + far, side="left") - lo
        j = np.arange(max(int(count.max(initial=0)), 0))
        idx = np.minimum(lo[:, None] + j[None, :], t.size - 1)
        return idx, j[None, :] < count[:, None]

    def _window_average(self, raw: np.ndarray) -> np.ndarray:
        """``(s * K, s' * K, s'' * K)`` at grid-clock times ``raw`` [s], shape ``(3, n)``.

        The window ``u in [-h1-h2, h1+h2]`` is cut at the kernel's kinks and at the nodes
        ``u = raw - t_k``; on each piece ``s^(n)(raw - u) K(u)`` is a polynomial of degree
        <= 3, integrated exactly by Simpson's rule; all weights are >= 0.
        """
        t = self.node_t_s
        h1, h2 = self._h
        far, near = h1 + h2, abs(h1 - h2)
        idx, real = self._window_nodes(raw)
        u_nodes = np.where(real, raw[:, None] - t[idx], far)
        kinks = np.broadcast_to(np.array([-far, -near, near, far]), (raw.size, 4))
        cuts = np.sort(np.concatenate([kinks, u_nodes], axis=1), axis=1)
        ua, ub = cuts[:, :-1], cuts[:, 1:]
        um = 0.5 * (ua + ub)
        k = np.searchsorted(t, raw[:, None] - um, side="right") - 1  # the piece of each cut
        total = np.zeros((3, raw.size))
        for u, weight in ((ua, 1.0), (um, 4.0), (ub, 1.0)):
            values = self._piece_values(k, raw[:, None] - u)
            total += np.sum(values * (weight * (ub - ua) / 6.0 * _kernel(u, self._h)),
                            axis=2)
        return total

    def _jerk_sums(self, raw: np.ndarray) -> np.ndarray:
        """``(s''' * K, s'''' * K)``: the node jumps of ``s''`` weighted by ``K`` and ``K'``."""
        idx, real = self._window_nodes(raw)
        jump = np.where(real, self._jump[idx], 0.0)
        u = raw[:, None] - self.node_t_s[idx]
        return np.stack([np.sum(jump * _kernel(u, self._h), axis=1),
                         np.sum(jump * _kernel_slope(u, self._h), axis=1)])

    def evaluate(self, t_s: np.ndarray) -> np.ndarray:
        """Arc length [m] and its first four time derivatives, shape ``(5, *t.shape)``."""
        t = np.clip(np.asarray(t_s, dtype=float), 0.0, self.duration_s)
        raw = np.ravel(self.raw_time(t))
        flat = np.empty((5, raw.size))
        step = max(1, _CHUNK // (self._max_nodes + 4))
        for start in range(0, raw.size, step):
            part = raw[start:start + step]
            flat[:3, start:start + step] = self._window_average(part)
            flat[3:, start:start + step] = self._jerk_sums(part)
        power = self.time_scale ** np.arange(5, dtype=float)
        out = flat.reshape((5, *t.shape)) / power.reshape((5,) + (1,) * t.ndim)
        # the held ends, exactly
        out[:, t <= 0.0] = 0.0
        out[:, t >= self.duration_s] = 0.0
        out[0, t >= self.duration_s] = self.length_m
        return out

    def check_times(self) -> np.ndarray:
        """Profile times [s] where the limits are checked: breakpoints and midpoints."""
        h1, h2 = self._h
        offsets = np.array([h1 + h2, h1 - h2, -h1 + h2, -h1 - h2])
        raw = (self.node_t_s[:, None] + offsets[None, :]).ravel()
        raw = np.unique(np.clip(raw, -h1 - h2, self.grid_duration_s + h1 + h2))
        mids = 0.5 * (raw[1:] + raw[:-1])
        quarter = 0.5 * (raw[1:] + mids)
        raw = np.sort(np.concatenate([raw, mids, quarter]))
        return (raw + h1 + h2) * self.time_scale


def fitted_time_scale(lam: np.ndarray, rounding: float) -> float:
    """The uniform slow-down ``>= 1`` that makes a smoothed profile keep every limit.

    Parameters
    ----------
    lam : numpy.ndarray
        The slow-down each checked instant needs [-] (``<= 1`` where the limits hold;
        see :func:`wmr_opt.planning.timing.limit_ratios`).
    rounding : float
        Relative rounding of the evaluated profile (:meth:`SmoothProfile.rounding`).

    Returns
    -------
    float
        With ``m = max(ROUNDING_SCALE, 1e3 rounding)``: ``max(lam) (1 + SCALE_MARGIN)``
        for a real slow-down (``max(lam) > 1 + m``), which also covers the values between
        the checked instants; ``max(1, max(lam)) (1 + m)`` when ``max(lam)`` is within
        ``m`` of 1, so that the arithmetic of the smoothing and of a check (bounded by
        ``rounding``) pushes no value, wherever evaluated, over a limit; 1 otherwise.
    """
    worst = float(np.max(lam))
    margin = max(ROUNDING_SCALE, 1e3 * rounding)
    if worst > 1.0 + margin:
        return worst * (1.0 + SCALE_MARGIN)
    if worst > 1.0 - margin:
        return max(1.0, worst) * (1.0 + margin)
    return 1.0
