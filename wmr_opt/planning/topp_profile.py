"""A grid speed profile made a smooth, rest-to-rest arc length ``s(t)``.

The grid optimum of :mod:`wmr_opt.planning.topp` is exactly a motion of constant
acceleration ``a_k`` on each interval: node times ``t_{k+1} = t_k + 2 ds / (v_k +
v_{k+1})`` with ``v_k = sqrt(b_k)``, and ``s(t)`` piecewise quadratic (C1; the
acceleration steps at the nodes). It is held at 0 before the start and at ``L`` after
the end.

**Smoothing.** ``s(t)`` is convolved in time with ``K = box(w1) * box(w2)`` (two
normalised boxes): ``s~ = s * K``. Then ``s~'' = a * K`` is C1 and ``s~'''`` is
continuous (piecewise linear), ``s~''''`` exists piecewise, so ``x_r = x(s~(t))`` has the
continuous third derivative the sliding-mode law needs. ``K`` is non-negative with unit
mass, so the smoothed speed and acceleration are averages of the unsmoothed ones and
keep ``|v| <= max_speed`` and ``|a| <= max_accel``; the motion starts at rest (all
derivatives 0) ``(w1 + w2)/2`` earlier and ends at rest as much later (the duration
grows by ``w1 + w2``). With a primitive ``S2`` (``S2'' = s``) the convolution is a
four-point difference, ``s~^(n)(t) = D[S2^(n)](t) / (w1 w2)``,
``D f(t) = f(t+h1+h2) - f(t+h1-h2) - f(t-h1+h2) + f(t-h1-h2)``, ``h_i = w_i/2``; the
second half is evaluated from the time-mirrored profile ``L - s(T - t)`` so that both
ends are exact (no cancellation of large primitives where the robot is at rest).

**Limits after smoothing.** The limits that depend on the position along the path
(lateral acceleration, wheel speeds, wheel torques) and the jerk are checked on the
smoothed profile at every breakpoint of ``s~'''`` and between them; if any is exceeded,
the whole profile is slowed uniformly, ``s(t) -> s(t / lam)``: speeds scale with
``1/lam``, ``(s'', s'^2)`` with ``1/lam^2`` (so every torque's dynamic part does, while
the disturbance offset stays within the limit by construction), jerk with ``1/lam^3``.
``lam`` is the smallest factor that satisfies every checked limit, times
``1 + SCALE_MARGIN`` for the values between the checked instants.
"""

from __future__ import annotations

import numpy as np
from scipy.interpolate import PPoly

from wmr_opt.errors import ConfigError

#: Width of each smoothing box without jerk bound [s].
SMOOTHING_S = 0.01
#: Relative margin on the uniform slow-down, for values between the checked instants.
SCALE_MARGIN = 1e-3


def _padded_ppoly(t: np.ndarray, s: np.ndarray, v: np.ndarray, a: np.ndarray,
                  pad_s: float) -> PPoly:
    """Piecewise-quadratic ``s(t)``, held at ``s[0]`` and ``s[-1]`` for ``pad_s`` around."""
    x = np.concatenate([[t[0] - pad_s], t, [t[-1] + pad_s]])
    c = np.zeros((3, t.size + 1))
    c[:, 0] = (0.0, 0.0, s[0])
    c[0, 1:-1] = 0.5 * a
    c[1, 1:-1] = v[:-1]
    c[2, 1:-1] = s[:-1]
    c[:, -1] = (0.0, 0.0, s[-1])
    return PPoly(c, x)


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
        pad = w1 + w2 + 1.0
        fwd = _padded_ppoly(t, s, v, a, pad).antiderivative(2)
        mir = _padded_ppoly(t[-1] - t[::-1], self.length_m - s[::-1], v[::-1], -a[::-1],
                            pad).antiderivative(2)
        self._fwd = [fwd.derivative(n) if n else fwd for n in range(5)]
        self._mir = [mir.derivative(n) if n else mir for n in range(5)]

    @property
    def duration_s(self) -> float:
        """Total duration [s], from rest to rest."""
        return self.time_scale * (self.grid_duration_s + self.widths_s[0] + self.widths_s[1])

    def scaled(self, time_scale: float) -> SmoothProfile:
        """The same profile slowed by ``time_scale`` (>= 1) [-]."""
        out = object.__new__(SmoothProfile)
        out.__dict__.update(self.__dict__)
        out.time_scale = float(time_scale)
        return out

    def _diff4(self, polys: list[PPoly], n: int, t: np.ndarray) -> np.ndarray:
        h1, h2 = self._h
        f = polys[n]
        return (f(t + h1 + h2) - f(t + h1 - h2) - f(t - h1 + h2) + f(t - h1 - h2)) / (
            4.0 * h1 * h2)

    def raw_time(self, t_s: np.ndarray) -> np.ndarray:
        """Time on the unscaled grid profile's clock [s] for profile times ``t_s`` [s]."""
        return np.asarray(t_s, dtype=float) / self.time_scale - sum(self._h)

    def evaluate(self, t_s: np.ndarray) -> np.ndarray:
        """Arc length [m] and its first four time derivatives, shape ``(5, *t.shape)``."""
        t = np.clip(np.asarray(t_s, dtype=float), 0.0, self.duration_s)
        raw = self.raw_time(t)
        T = self.grid_duration_s
        first = raw <= 0.5 * T
        out = np.empty((5, *t.shape))
        for n in range(5):
            fwd = self._diff4(self._fwd, n, np.where(first, raw, 0.0))
            mir = self._diff4(self._mir, n, np.where(first, 0.0, T - raw))
            back = (self.length_m if n == 0 else 0.0) - (-1.0) ** n * mir
            out[n] = np.where(first, fwd, back) / self.time_scale**n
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
