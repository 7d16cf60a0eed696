"""Reference trajectories: the one type the planner produces and the simulator consumes.

A :class:`Trajectory` is immutable, has a ``duration_s`` and a vectorised
:meth:`Trajectory.evaluate` that returns the reference position ``x_r``, ``y_r`` and
heading ``phi_r`` with their first three time derivatives, as arrays shaped like ``t``.
After ``duration_s`` the end point is held (all derivatives zero); before 0 the start
point is held.

Provided here: :class:`CircleTrajectory`, :class:`LineTrajectory`,
:class:`FigureEightTrajectory` and :class:`WaypointTrajectory` (the paper's cubic spline
through waypoints, re-timed by true arc length at a cruise speed). The generic
:class:`PathTrajectory` (a geometric path parameterised by arc length plus a
:class:`SpeedProfile`) is what the planner builds on.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np

from wmr_opt.errors import ConfigError

#: Speed below which the heading is taken from higher derivatives [m/s].
_REST_SPEED_MPS = 1e-9


@dataclass(frozen=True)
class ReferenceSample:
    """A trajectory evaluated at times ``t_s``.

    Attributes
    ----------
    t_s : numpy.ndarray
        The evaluation times [s], any shape ``S``.
    x : numpy.ndarray
        Shape ``(4, *S)``: ``x_r`` [m], ``dx_r/dt`` [m/s], ``d2x_r/dt2`` [m/s^2],
        ``d3x_r/dt3`` [m/s^3].
    y : numpy.ndarray
        Shape ``(4, *S)``: the same for ``y_r``.
    phi : numpy.ndarray
        Shape ``(4, *S)``: heading ``phi_r`` [rad] (direction of the reference velocity,
        continuous where the trajectory defines it), and its derivatives [rad/s],
        [rad/s^2], [rad/s^3].
    """

    t_s: np.ndarray
    x: np.ndarray
    y: np.ndarray
    phi: np.ndarray

    @property
    def speed_mps(self) -> np.ndarray:
        """Reference speed ``sqrt(dx_r^2 + dy_r^2)`` [m/s], shaped like ``t_s``."""
        return np.hypot(self.x[1], self.y[1])


def heading_from_derivatives(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Heading of the velocity vector and its first three time derivatives.

    Parameters
    ----------
    x, y : numpy.ndarray
        Shape ``(5, *S)``: position [m] and its first four time derivatives.

    Returns
    -------
    numpy.ndarray
        Shape ``(4, *S)``: ``phi`` [rad] wrapped to (-pi, pi], and ``dphi`` [rad/s],
        ``d2phi`` [rad/s^2], ``d3phi`` [rad/s^3]. Where the speed is zero the heading is
        the direction of the first non-zero higher derivative (the limit of a start
        from rest) and its derivatives are 0.
    """
    x1, x2, x3, x4 = x[1], x[2], x[3], x[4]
    y1, y2, y3, y4 = y[1], y[2], y[3], y[4]
    speed2 = x1 * x1 + y1 * y1
    moving = speed2 > _REST_SPEED_MPS**2
    # Direction at rest: acceleration, else jerk, else 0.
    acc2 = x2 * x2 + y2 * y2
    rest_heading = np.where(acc2 > 0.0, np.arctan2(y2, x2), np.arctan2(y3, x3))
    phi = np.where(moving, np.arctan2(y1, x1), rest_heading)
    safe = np.where(moving, speed2, 1.0)
    num = x1 * y2 - y1 * x2  # N = x' y'' - y' x''
    dnum = x1 * y3 - y1 * x3  # N'
    ddnum = x2 * y3 - y2 * x3 + x1 * y4 - y1 * x4  # N''
    den = safe  # D = x'^2 + y'^2
    dden = 2.0 * (x1 * x2 + y1 * y2)
    ddden = 2.0 * (x2 * x2 + y2 * y2 + x1 * x3 + y1 * y3)
    w = num / den
    dw = (dnum * den - num * dden) / den**2
    # d/dt of (N' D - N D') / D^2
    ddw = ((ddnum * den - num * ddden) * den - 2.0 * (dnum * den - num * dden) * dden) / den**3
    zero = np.zeros_like(phi)
    return np.stack(
        [phi, np.where(moving, w, zero), np.where(moving, dw, zero), np.where(moving, ddw, zero)]
    )


class Trajectory(ABC):
    """A time-parameterised planar reference for the axle midpoint.

    Subclasses implement :meth:`_derivatives`, which returns the position and its first
    four derivatives on ``0 <= t <= duration_s``; this class clips, holds the end points
    and derives the heading.
    """

    #: Total duration [s]; the end point is held afterwards.
    duration_s: float

    @abstractmethod
    def _derivatives(self, t_s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Return ``(x, y)``, each of shape ``(5, *t.shape)``, for ``t`` in [0, duration]."""

    def _heading(self, t_s: np.ndarray, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Heading and derivatives; subclasses with a closed form may override."""
        return heading_from_derivatives(x, y)

    def evaluate(self, t_s: np.ndarray | float) -> ReferenceSample:
        """Evaluate the reference at times ``t_s`` [s] (any shape).

        Parameters
        ----------
        t_s : array_like
            Times [s]. Values outside ``[0, duration_s]`` hold the nearest end point
            with zero derivatives.

        Returns
        -------
        ReferenceSample
            Position, heading and their derivatives to third order, shaped like ``t_s``.
        """
        t = np.asarray(t_s, dtype=float)
        tc = np.clip(t, 0.0, self.duration_s)
        x, y = self._derivatives(tc)
        phi = self._heading(tc, x, y)
        outside = (t > self.duration_s) | (t < 0.0)
        if np.any(outside):
            x = x.copy()
            y = y.copy()
            phi = phi.copy()
            for k in range(1, 5):
                x[k] = np.where(outside, 0.0, x[k])
                y[k] = np.where(outside, 0.0, y[k])
            for k in range(1, 4):
                phi[k] = np.where(outside, 0.0, phi[k])
        return ReferenceSample(t_s=t, x=x[:4], y=y[:4], phi=phi)

    def holds(self, t_s: np.ndarray | float) -> np.ndarray:
        """Where the law should hold the reference's pose: from ``duration_s`` on.

        There the law holds the pose (its arrival mode: a signed speed target and the
        reference heading, docs/equations.md §6.2) rather than chase the direction of a
        commanded velocity that has vanished. A trajectory that also rests before its
        end (a turn on the spot between legs) says so here.

        Parameters
        ----------
        t_s : array_like
            Times [s].

        Returns
        -------
        numpy.ndarray
            Booleans shaped like ``t_s``.
        """
        return np.asarray(t_s, dtype=float) >= self.duration_s


def _positive(name: str, value: float) -> float:
    value = float(value)
    if not math.isfinite(value) or value <= 0.0:
        raise ConfigError(f"{name}: expected a positive finite number, got {value!r}")
    return value


#: Largest magnitude accepted for a reference's derivatives (4th order) [SI].
_MAX_DERIVATIVE = 1e150


def _finite_derivatives(names: str, amplitude: float, rate: float) -> None:
    """Refuse a periodic reference whose 4th derivative ``amplitude * rate^4`` overflows."""
    log_peak = math.log(amplitude) + 4.0 * math.log(abs(rate)) if rate else -math.inf
    if log_peak > math.log(_MAX_DERIVATIVE):
        raise ConfigError(f"{names}: the reference's derivatives overflow (4th derivative "
                          f"{amplitude:g} * {abs(rate):g}^4 > {_MAX_DERIVATIVE:g}); expected "
                          "a size and speed giving finite accelerations")


@dataclass(frozen=True)
class CircleTrajectory(Trajectory):
    """Uniform motion on a circle.

    Parameters
    ----------
    center_m : tuple of float
        Centre (x, y) [m].
    radius_m : float
        Radius [m], > 0.
    speed_mps : float
        Speed along the circle [m/s], > 0.
    start_angle_rad : float
        Polar angle of the start point about the centre [rad], counter-clockwise from +x.
    duration_s : float
        Duration [s].
    clockwise : bool
        Direction of travel; counter-clockwise by default.
    """

    center_m: tuple[float, float] = (0.0, 0.0)
    radius_m: float = 0.5
    speed_mps: float = 0.1
    start_angle_rad: float = 0.0
    duration_s: float = 20.0
    clockwise: bool = False

    def __post_init__(self) -> None:
        _positive("radius_m", self.radius_m)
        _positive("speed_mps", self.speed_mps)
        _positive("duration_s", self.duration_s)
        _finite_derivatives("reference.radius_m, reference.speed_mps", self.radius_m,
                            self.speed_mps / self.radius_m)

    @property
    def _rate(self) -> float:
        sign = -1.0 if self.clockwise else 1.0
        return sign * self.speed_mps / self.radius_m

    def _derivatives(self, t_s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        om = self._rate
        ang = self.start_angle_rad + om * t_s
        c, s = np.cos(ang), np.sin(ang)
        r = self.radius_m
        x = np.stack([self.center_m[0] + r * c, -r * om * s, -r * om**2 * c, r * om**3 * s,
                      r * om**4 * c])
        y = np.stack([self.center_m[1] + r * s, r * om * c, -r * om**2 * s, -r * om**3 * c,
                      r * om**4 * s])
        return x, y

    def _heading(self, t_s: np.ndarray, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        om = self._rate
        offset = -math.pi / 2 if self.clockwise else math.pi / 2
        phi = self.start_angle_rad + offset + om * t_s
        phi = (phi + math.pi) % (2 * math.pi) - math.pi  # wrapped; rates are exact
        return np.stack([phi, np.full_like(t_s, om), np.zeros_like(t_s), np.zeros_like(t_s)])


@dataclass(frozen=True)
class LineTrajectory(Trajectory):
    """Uniform motion along a straight line.

    Parameters
    ----------
    start_m : tuple of float
        Start point (x, y) [m].
    heading_rad : float
        Direction of travel [rad], counter-clockwise from +x.
    speed_mps : float
        Speed [m/s], > 0.
    duration_s : float
        Duration [s].
    """

    start_m: tuple[float, float] = (0.0, 0.0)
    heading_rad: float = 0.0
    speed_mps: float = 0.1
    duration_s: float = 20.0

    def __post_init__(self) -> None:
        _positive("speed_mps", self.speed_mps)
        _positive("duration_s", self.duration_s)

    def _derivatives(self, t_s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        c, s = math.cos(self.heading_rad), math.sin(self.heading_rad)
        z = np.zeros_like(t_s)
        d = self.speed_mps * t_s
        x = np.stack([self.start_m[0] + c * d, np.full_like(t_s, c * self.speed_mps), z, z, z])
        y = np.stack([self.start_m[1] + s * d, np.full_like(t_s, s * self.speed_mps), z, z, z])
        return x, y


@dataclass(frozen=True)
class FigureEightTrajectory(Trajectory):
    """A lemniscate of Gerono: ``x = cx + A sin(W t)``, ``y = cy + (A/2) sin(2 W t)``.

    Parameters
    ----------
    center_m : tuple of float
        Crossing point (x, y) [m].
    amplitude_m : float
        Half-width A of the figure eight [m].
    period_s : float
        Time for one full figure eight [s]; ``W = 2 pi / period_s``.
    duration_s : float
        Duration [s].
    """

    center_m: tuple[float, float] = (0.0, 0.0)
    amplitude_m: float = 0.5
    period_s: float = 40.0
    duration_s: float = 20.0

    def __post_init__(self) -> None:
        _positive("amplitude_m", self.amplitude_m)
        _positive("period_s", self.period_s)
        _positive("duration_s", self.duration_s)
        _finite_derivatives("reference.amplitude_m, reference.period_s", self.amplitude_m,
                            2 * math.pi / self.period_s)

    def _derivatives(self, t_s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        a = self.amplitude_m
        w = 2 * math.pi / self.period_s
        s1, c1 = np.sin(w * t_s), np.cos(w * t_s)
        s2, c2 = np.sin(2 * w * t_s), np.cos(2 * w * t_s)
        x = np.stack([self.center_m[0] + a * s1, a * w * c1, -a * w**2 * s1, -a * w**3 * c1,
                      a * w**4 * s1])
        h = a / 2
        w2 = 2 * w
        y = np.stack([self.center_m[1] + h * s2, h * w2 * c2, -h * w2**2 * s2,
                      -h * w2**3 * c2, h * w2**4 * s2])
        return x, y


@dataclass(frozen=True)
class SpeedProfile:
    """Arc length against time: cruise at ``speed_mps`` with smooth ramps at both ends.

    The speed follows a quintic smoothstep from 0 to the cruise speed over
    ``ramp_s`` at the start and back to 0 at the end, so acceleration and jerk are
    continuous and the peak acceleration is ``1.875 * speed / ramp``. With
    ``ramp_s = 0`` the motion starts and ends at cruise speed.

    Parameters
    ----------
    length_m : float
        Path length [m].
    speed_mps : float
        Cruise speed [m/s].
    ramp_s : float
        Duration of each ramp [s] (0 for none).
    """

    length_m: float
    speed_mps: float
    ramp_s: float = 0.0

    def __post_init__(self) -> None:
        _positive("speed_mps", self.speed_mps)
        if self.length_m < 0 or not math.isfinite(self.length_m):
            raise ConfigError(f"length_m: expected a finite length >= 0 m, got {self.length_m}")
        if self.ramp_s < 0 or not math.isfinite(self.ramp_s):
            raise ConfigError(f"ramp_s: expected a finite duration >= 0 s, got {self.ramp_s}")
        # Each ramp covers speed * ramp / 2; shorten ramps on short paths.
        if self.speed_mps * self.ramp_s > self.length_m:
            object.__setattr__(self, "ramp_s", self.length_m / self.speed_mps)

    @classmethod
    def with_acceleration(cls, length_m: float, speed_mps: float,
                          max_accel_mps2: float | None) -> SpeedProfile:
        """Build a profile whose peak ramp acceleration is ``max_accel_mps2`` [m/s^2].

        ``None`` means no ramps (start and end at cruise speed).
        """
        if max_accel_mps2 is None:
            return cls(length_m, speed_mps, 0.0)
        _positive("max_accel_mps2", max_accel_mps2)
        return cls(length_m, speed_mps, 1.875 * speed_mps / max_accel_mps2)

    @property
    def duration_s(self) -> float:
        """Total duration [s]."""
        if self.length_m == 0.0:
            return 0.0
        return self.length_m / self.speed_mps + self.ramp_s

    def evaluate(self, t_s: np.ndarray) -> np.ndarray:
        """Arc length and its first four time derivatives, shape ``(5, *t.shape)``."""
        t = np.clip(np.asarray(t_s, dtype=float), 0.0, self.duration_s)
        v, T, L = self.speed_mps, self.ramp_s, self.length_m
        if T == 0.0:
            z = np.zeros_like(t)
            return np.stack([v * t, np.full_like(t, v), z, z, z])

        def ramp(tau: np.ndarray) -> np.ndarray:
            # speed sigma(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5; returns s and derivatives
            # of the accelerating ramp at tau = t/T in [0, 1].
            tau = np.clip(tau, 0.0, 1.0)
            big = T * (2.5 * tau**4 - 3.0 * tau**5 + tau**6)  # integral of sigma, times T
            sig = 10 * tau**3 - 15 * tau**4 + 6 * tau**5
            d1 = (30 * tau**2 - 60 * tau**3 + 30 * tau**4) / T
            d2 = (60 * tau - 180 * tau**2 + 120 * tau**3) / T**2
            d3 = (60 - 360 * tau + 360 * tau**2) / T**3
            return np.stack([v * big, v * sig, v * d1, v * d2, v * d3])

        total = self.duration_s
        up = ramp(t / T)
        down = ramp((total - t) / T)  # the end ramp is the start ramp mirrored in time
        in_up = t < T
        in_down = t > total - T
        out = np.empty((5, *t.shape))
        for k in range(5):
            if k == 0:
                cruise = v * T / 2 + v * (t - T)
                mirrored = L - down[0]
            else:
                cruise = np.full_like(t, v) if k == 1 else np.zeros_like(t)
                mirrored = down[k] if k % 2 == 1 else -down[k]
            out[k] = np.where(in_up, up[k], np.where(in_down, mirrored, cruise))
        return out

    def holds(self, t_s: np.ndarray) -> np.ndarray:
        """Where the arc length rests, or has only just left rest, before its end.

        None here: the path is driven in one go (:meth:`LegsProfile.holds`).

        Parameters
        ----------
        t_s : numpy.ndarray
            Times [s].

        Returns
        -------
        numpy.ndarray
            Booleans shaped like ``t_s``.
        """
        return np.zeros(np.shape(t_s), dtype=bool)


class ArcLengthPath:
    """A C4-smooth planar path parameterised by arc length.

    Built by sampling a parametric curve densely, measuring its arc length, and fitting
    a quintic interpolating spline to the positions at uniform arc-length spacing, so the
    derivatives up to fourth order are continuous and ``|dP/ds| = 1`` to within the
    sampling accuracy.

    Parameters
    ----------
    s_m : numpy.ndarray
        Increasing arc-length stations [m], starting at 0.
    points_m : numpy.ndarray
        Shape ``(len(s_m), 2)``: positions [m] at those stations.
    end_derivatives : tuple of numpy.ndarray, optional
        ``(dP/ds, d2P/ds2)`` at the start and ``(dP/ds, d2P/ds2)`` at the end (each
        shape ``(2,)``), imposed as end conditions of the quintic fit; the default
        is scipy's not-a-knot condition.
    """

    def __init__(self, s_m: np.ndarray, points_m: np.ndarray,
                 end_derivatives: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]
                 | None = None) -> None:
        from scipy.interpolate import make_interp_spline  # here: `import wmr_opt` stays light

        s = np.asarray(s_m, dtype=float)
        pts = np.asarray(points_m, dtype=float)
        if s.ndim != 1 or pts.shape != (s.size, 2) or s.size < 2:
            raise ConfigError("ArcLengthPath: expected stations s (n,) and points (n, 2), n >= 2")
        self.length_m = float(s[-1])
        k = 5 if s.size >= 6 else min(3, s.size - 1)
        bc = None
        if end_derivatives is not None and k == 5:
            # (dP/ds, d2P/ds2) at the start, then at the end: exact tangents/curvatures.
            d1a, d2a, d1b, d2b = (np.asarray(v, dtype=float) for v in end_derivatives)
            bc = ([(1, d1a), (2, d2a)], [(1, d1b), (2, d2b)])
        self._spline = make_interp_spline(s, pts, k=k, bc_type=bc)
        self._derivs = [self._spline.derivative(i) if i else self._spline for i in range(5)]

    def evaluate(self, s_m: np.ndarray) -> np.ndarray:
        """Position and derivatives w.r.t. arc length, shape ``(5, *s.shape, 2)``."""
        s = np.clip(np.asarray(s_m, dtype=float), 0.0, self.length_m)
        return np.stack([d(s) for d in self._derivs])

    @classmethod
    def through_waypoints(cls, points_m: np.ndarray, spacing_m: float = 0.005,
                          start_heading_rad: float | None = None) -> ArcLengthPath:
        """The paper's cubic spline through waypoints, re-parameterised by arc length.

        Parameters
        ----------
        points_m : numpy.ndarray
            Shape ``(n, 2)``, n >= 2: waypoints [m]. Consecutive duplicates are dropped.
        spacing_m : float
            Arc-length spacing of the re-sampling [m].
        start_heading_rad : float, optional
            Tangent direction at the first waypoint [rad]; natural end conditions
            otherwise.
        """
        from scipy.interpolate import CubicSpline  # here: `import wmr_opt` stays light

        pts = np.asarray(points_m, dtype=float)
        if pts.ndim != 2 or pts.shape[1] != 2 or not np.all(np.isfinite(pts)):
            raise ConfigError("points_m: expected a list of finite [x, y] pairs in metres")
        keep = np.ones(len(pts), dtype=bool)
        keep[1:] = np.any(np.abs(np.diff(pts, axis=0)) > 1e-12, axis=1)
        pts = pts[keep]
        if len(pts) < 2:
            raise ConfigError("points_m: expected at least 2 distinct waypoints")
        chord = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))])
        if start_heading_rad is None:
            bc: object = "natural" if len(pts) > 2 else "not-a-knot"
        else:
            tangent = np.array([math.cos(start_heading_rad), math.sin(start_heading_rad)])
            bc = ((1, tangent), (2, np.zeros(2)))
        if len(pts) == 2 and start_heading_rad is None:
            spline = CubicSpline(chord, pts, bc_type=((2, np.zeros(2)), (2, np.zeros(2))))
        else:
            spline = CubicSpline(chord, pts, bc_type=bc)
        # Arc length by dense sampling (Simpson on 64 sub-intervals per segment).
        u = np.concatenate([np.linspace(a, b, 65)[:-1] for a, b in zip(chord[:-1], chord[1:],
                                                                        strict=True)]
                           + [chord[-1:]])
        speed = np.linalg.norm(spline(u, 1), axis=1)
        ds = np.diff(u) * 0.5 * (speed[1:] + speed[:-1])
        s_of_u = np.concatenate([[0.0], np.cumsum(ds)])
        length = float(s_of_u[-1])
        n = max(8, int(math.ceil(length / spacing_m)) + 1)
        s_new = np.linspace(0.0, length, n)
        u_new = np.interp(s_new, s_of_u, u)
        return cls(s_new, spline(u_new))


def _time_derivatives(P: np.ndarray, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``x, y`` and their first four time derivatives of ``P(s(t))`` (chain rule).

    ``P`` is ``(5, *S, 2)``: the path's position and derivatives by arc length at
    ``s[0]``; ``s`` is ``(5, *S)``: arc length and its time derivatives.
    """
    s1, s2, s3, s4 = s[1][..., None], s[2][..., None], s[3][..., None], s[4][..., None]
    d0 = P[0]
    d1 = P[1] * s1
    d2 = P[2] * s1**2 + P[1] * s2
    d3 = P[3] * s1**3 + 3 * P[2] * s1 * s2 + P[1] * s3
    d4 = (P[4] * s1**4 + 6 * P[3] * s1**2 * s2 + P[2] * (3 * s2**2 + 4 * s1 * s3)
          + P[1] * s4)
    out = np.stack([d0, d1, d2, d3, d4])  # (5, *S, 2)
    return out[..., 0], out[..., 1]


class PathTrajectory(Trajectory):
    """A geometric path followed with a speed profile: ``P(t) = path(s(t))``.

    Parameters
    ----------
    path : ArcLengthPath
        The path, parameterised by arc length.
    profile : SpeedProfile
        Arc length against time.
    """

    def __init__(self, path: ArcLengthPath, profile: SpeedProfile) -> None:
        self.path = path
        self.profile = profile
        self.duration_s = profile.duration_s

    def _derivatives(self, t_s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        s = self.profile.evaluate(t_s)  # (5, *S)
        return _time_derivatives(self.path.evaluate(s[0]), s)

    def _heading(self, t_s: np.ndarray, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Heading from the derivatives; at rest, the path's tangent direction.

        A start from rest with a smooth ramp has zero velocity, acceleration and jerk
        at ``t = 0``; the limit of the heading there is the path tangent.
        """
        phi = heading_from_derivatives(x, y)
        rest = np.hypot(x[1], y[1]) <= _REST_SPEED_MPS
        if np.any(rest):
            tangent = self.path.evaluate(self.profile.evaluate(t_s)[0])[1]
            phi = phi.copy()
            phi[0] = np.where(rest, np.arctan2(tangent[..., 1], tangent[..., 0]), phi[0])
        return phi

    def holds(self, t_s: np.ndarray | float) -> np.ndarray:
        """Where the law should hold the reference's pose.

        From ``duration_s`` on, and where the profile rests between legs or has only
        just left rest (:meth:`SpeedProfile.holds`; a profile without the method, such
        as the time-optimal one, is driven in one go).
        """
        t = np.asarray(t_s, dtype=float)
        rests = getattr(self.profile, "holds", None)
        return (t >= self.duration_s) | (rests(t) if rests is not None else False)


class WaypointTrajectory(PathTrajectory):
    """The paper's cubic spline through waypoints, timed by arc length at a cruise speed.

    Parameters
    ----------
    points_m : array_like
        Waypoints, shape ``(n, 2)`` [m].
    speed_mps : float
        Cruise speed [m/s].
    max_accel_mps2 : float, optional
        Peak acceleration of the smooth start and stop ramps [m/s^2]; ``None`` (the
        default) starts and ends at cruise speed, as the paper's reference does.
    start_heading_rad : float, optional
        Tangent direction at the first waypoint [rad].
    """

    def __init__(self, points_m: np.ndarray, speed_mps: float = 0.1,
                 max_accel_mps2: float | None = None,
                 start_heading_rad: float | None = None) -> None:
        path = ArcLengthPath.through_waypoints(np.asarray(points_m, dtype=float),
                                               start_heading_rad=start_heading_rad)
        super().__init__(path, SpeedProfile.with_acceleration(path.length_m, speed_mps,
                                                              max_accel_mps2))


#: Peak of the quintic smoothstep's rate, ``max d sigma / d tau``.
SMOOTHSTEP_PEAK_RATE = 1.875
#: Peak of the quintic smoothstep's second derivative, ``max |d2 sigma / d tau2|``
#: (``10 / sqrt(3)``, at ``tau = 1/2 -+ sqrt(3)/6``).
SMOOTHSTEP_PEAK_ACCEL = 10.0 / math.sqrt(3.0)


def smoothstep(tau: np.ndarray) -> np.ndarray:
    """``sigma(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5`` and its first three derivatives.

    Parameters
    ----------
    tau : numpy.ndarray
        Normalised time, clipped to [0, 1].

    Returns
    -------
    numpy.ndarray
        Shape ``(4, *tau.shape)``: ``sigma`` and ``d^k sigma / d tau^k``, k = 1..3.
    """
    tau = np.clip(tau, 0.0, 1.0)
    return np.stack([10 * tau**3 - 15 * tau**4 + 6 * tau**5,
                     30 * tau**2 - 60 * tau**3 + 30 * tau**4,
                     60 * tau - 180 * tau**2 + 120 * tau**3,
                     60 - 360 * tau + 360 * tau**2])


def turn_duration_s(turn_rad: float, max_yaw_rate_radps: float,
                    max_yaw_accel_radps2: float = math.inf) -> float:
    """Duration of a turn on the spot by a quintic smoothstep of the heading [s].

    The shortest for which the peak yaw rate ``1.875 |turn| / T`` and the peak yaw
    acceleration ``5.77 |turn| / T^2`` stay within the bounds; 0 for no turn.

    Parameters
    ----------
    turn_rad : float
        Signed turn [rad].
    max_yaw_rate_radps : float
        Peak yaw rate [rad/s], > 0.
    max_yaw_accel_radps2 : float
        Peak yaw acceleration [rad/s^2], > 0 (``inf``: unbounded).
    """
    turn = abs(float(turn_rad))
    if turn == 0.0:
        return 0.0
    by_rate = SMOOTHSTEP_PEAK_RATE * turn / _positive("max_yaw_rate_radps", max_yaw_rate_radps)
    by_accel = math.sqrt(SMOOTHSTEP_PEAK_ACCEL * turn
                         / _positive("max_yaw_accel_radps2", max_yaw_accel_radps2)) \
        if math.isfinite(max_yaw_accel_radps2) else 0.0
    return max(by_rate, by_accel)


@dataclass(frozen=True)
class PathStop:
    """A point of a path where the robot comes to rest and turns on the spot.

    Attributes
    ----------
    arc_length_m : float
        Where along the path [m].
    position_m : tuple of float
        ``(x, y)`` [m].
    heading_rad : float
        Heading on arrival (the path's tangent, or the start heading) [rad].
    turn_rad : float
        Signed turn on the spot, counter-clockwise positive, in (-pi, pi] [rad].
    """

    arc_length_m: float
    position_m: tuple[float, float]
    heading_rad: float
    turn_rad: float

    def as_dict(self) -> dict[str, float | list[float]]:
        """The stop as JSON-ready values (``arc_length_m``, ``position_m``, ``turn_rad``)."""
        return {"arc_length_m": self.arc_length_m, "position_m": list(self.position_m),
                "turn_rad": self.turn_rad}


class JoinedPath:
    """Paths joined end to end, parameterised by the total arc length.

    Position is continuous at a join; the tangent may turn there (a stop where the
    robot turns on the spot, :class:`StopsTrajectory`). At a join, :meth:`evaluate`
    gives the leg that ends there (the start of the path: the first leg).

    Parameters
    ----------
    legs : sequence of ArcLengthPath
        The legs, each of positive length, each starting where the previous ends.
    """

    def __init__(self, legs: list[ArcLengthPath] | tuple[ArcLengthPath, ...]) -> None:
        self.legs = tuple(legs)
        if not self.legs:
            raise ConfigError("JoinedPath: expected at least one leg")
        lengths = np.array([leg.length_m for leg in self.legs], dtype=float)
        if not np.all(lengths > 0):
            raise ConfigError("JoinedPath: expected legs of positive length")
        self.offsets_m = np.concatenate([[0.0], np.cumsum(lengths)[:-1]])
        self.length_m = float(np.sum(lengths))

    def leg_index(self, s_m: np.ndarray) -> np.ndarray:
        """Index of the leg holding each arc length (at a join, the leg ending there)."""
        s = np.clip(np.asarray(s_m, dtype=float), 0.0, self.length_m)
        return np.searchsorted(self.offsets_m[1:], s, side="left")

    def evaluate(self, s_m: np.ndarray) -> np.ndarray:
        """Position and derivatives w.r.t. arc length, shape ``(5, *s.shape, 2)``."""
        s = np.clip(np.asarray(s_m, dtype=float), 0.0, self.length_m)
        return self.evaluate_legs(s - self.offsets_m[self.leg_index(s)], self.leg_index(s))

    def evaluate_legs(self, local_m: np.ndarray, which: np.ndarray) -> np.ndarray:
        """Leg ``which`` at its own arc length ``local_m``, shape ``(5, *S, 2)``."""
        local = np.asarray(local_m, dtype=float)
        out = np.zeros((5, *local.shape, 2))
        for j, leg in enumerate(self.legs):
            sel = which == j
            if np.any(sel):
                out[:, sel] = leg.evaluate(local[sel])
        return out

    def tangent_angles(self) -> tuple[np.ndarray, np.ndarray]:
        """Each leg's tangent direction at its start and at its end [rad]."""
        ends = [(leg.evaluate(np.array([0.0]))[1][0], leg.evaluate(np.array([leg.length_m]))[1][0])
                for leg in self.legs]
        start = np.array([math.atan2(a[1], a[0]) for a, _ in ends])
        end = np.array([math.atan2(b[1], b[0]) for _, b in ends])
        return start, end


def wrap_angle(angle_rad: np.ndarray | float) -> np.ndarray:
    """Angle wrapped to (-pi, pi] [rad]."""
    return np.pi - np.mod(np.pi - np.asarray(angle_rad, dtype=float), 2 * np.pi)


class LegsProfile(SpeedProfile):
    """Arc length against time along legs driven from rest to rest, with pauses between.

    Each leg follows :meth:`SpeedProfile.with_acceleration` (its own cruise speed, ramps
    of peak acceleration ``max_accel_mps2`` at both ends); before each leg the profile
    rests for its pause (a turn on the spot).

    Parameters
    ----------
    legs_m : sequence of float
        Leg lengths [m], > 0.
    pauses_s : sequence of float
        Rest before each leg [s] (0 for none).
    speed_mps : float or sequence of float
        Cruise speed, one for all legs or one per leg [m/s].
    max_accel_mps2 : float
        Peak acceleration of each leg's ramps [m/s^2].
    """

    def __init__(self, legs_m: list[float], pauses_s: list[float],
                 speed_mps: float | list[float], max_accel_mps2: float) -> None:
        speeds = ([float(speed_mps)] * len(legs_m) if np.ndim(speed_mps) == 0
                  else [float(v) for v in speed_mps])  # type: ignore[union-attr]
        super().__init__(float(sum(legs_m)), max(speeds), 0.0)
        object.__setattr__(self, "legs", [SpeedProfile.with_acceleration(
            length, speed, max_accel_mps2) for length, speed in zip(legs_m, speeds,
                                                                      strict=True)])
        starts, t = [], 0.0
        for pause_s, leg in zip(pauses_s, self.legs, strict=True):
            t += pause_s
            starts.append(t)
            t += leg.duration_s
        object.__setattr__(self, "leg_starts_s", np.array(starts))
        object.__setattr__(self, "leg_offsets_m",
                           np.concatenate([[0.0], np.cumsum(legs_m)[:-1]]))
        object.__setattr__(self, "pauses_s", np.array(pauses_s, dtype=float))
        object.__setattr__(self, "total_s", t)

    @property
    def duration_s(self) -> float:
        """Total duration [s], pauses included."""
        return self.total_s

    def leg_of(self, t_s: np.ndarray) -> np.ndarray:
        """Index of the leg under way or last finished at each time (pauses: the next leg's)."""
        ends = self.leg_starts_s + np.array([leg.duration_s for leg in self.legs])
        return np.clip(np.searchsorted(ends, t_s, side="left"), 0, len(self.legs) - 1)

    def holds(self, t_s: np.ndarray) -> np.ndarray:
        """Where the profile rests between legs, and the next leg's first half ramp.

        From the end of a leg (or ``t = 0``) to the start of the next, wherever that
        takes time (a turn on the spot), and on until the next leg reaches half its
        cruise speed (the middle of its ramp). The law holds the pose there (its
        arrival mode, docs/equations.md §6.2): at a reference speed below the error's
        ``gamma |e|`` the direction of the commanded velocity ``p`` is the error's, and
        the tracking law, whose speed target ``|p|`` is unsigned, would drive a robot
        that a turn left a fraction of a millimetre ahead further ahead.

        Parameters
        ----------
        t_s : numpy.ndarray
            Times [s].

        Returns
        -------
        numpy.ndarray
            Booleans shaped like ``t_s`` (closed intervals).
        """
        t = np.asarray(t_s, dtype=float)
        starts = np.asarray(self.leg_starts_s, dtype=float)
        ends = starts + np.array([leg.duration_s for leg in self.legs])
        previous = np.concatenate([[0.0], ends[:-1]])
        out = np.zeros(t.shape, dtype=bool)
        for begin, start, leg in zip(previous, starts, self.legs, strict=True):
            if start > begin:
                out |= (t >= begin) & (t <= start + leg.ramp_s / 2)
        return out

    def evaluate(self, t_s: np.ndarray) -> np.ndarray:
        """Arc length and its first four time derivatives, shape ``(5, *t.shape)``."""
        t = np.clip(np.asarray(t_s, dtype=float), 0.0, self.total_s)
        which = self.leg_of(t)
        out = np.zeros((5, *t.shape))
        for j, leg in enumerate(self.legs):
            sel = which == j
            if np.any(sel):
                local = leg.evaluate(t[sel] - self.leg_starts_s[j])  # 0 before the leg
                out[:, sel] = local
                out[0, sel] += self.leg_offsets_m[j]
        return out


class StopsTrajectory(PathTrajectory):
    """A path with stops: each leg from rest to rest, a turn on the spot at each stop.

    The robot follows leg ``j`` of a :class:`JoinedPath` with its own speed profile
    (:class:`LegsProfile`), comes to rest at its end, turns on the spot by a quintic
    smoothstep of the heading (peak yaw rate and acceleration bounded,
    :func:`turn_duration_s`) and starts the next leg from rest. Position, heading and
    their derivatives the law uses (``x, y`` to third order, ``phi`` to second) are
    continuous; the heading's third derivative steps at a turn's ends, as the arc
    length's fourth does at a ramp's.

    Parameters
    ----------
    path : JoinedPath
        The legs.
    stops : sequence of PathStop
        The turns: each at the start of a leg (the path's start for a turn from a
        start heading, else a join). A join without a stop must join tangentially.
    speed_mps : float or sequence of float
        Cruise speed, one or one per leg [m/s].
    max_accel_mps2 : float
        Peak acceleration of each leg's ramps [m/s^2].
    max_yaw_rate_radps : float
        Peak yaw rate of the turns [rad/s].
    max_yaw_accel_radps2 : float
        Peak yaw acceleration of the turns [rad/s^2].
    """

    def __init__(self, path: JoinedPath, stops: list[PathStop] | tuple[PathStop, ...],
                 speed_mps: float | list[float], max_accel_mps2: float,
                 max_yaw_rate_radps: float, max_yaw_accel_radps2: float = math.inf) -> None:
        n = len(path.legs)
        self.stops = tuple(stops)
        self.turn_from = np.zeros(n)
        self.turn_by = np.zeros(n)
        turns_s = np.zeros(n)
        for stop in self.stops:
            j = int(np.argmin(np.abs(path.offsets_m - stop.arc_length_m)))
            if abs(path.offsets_m[j] - stop.arc_length_m) > 1e-9 * max(1.0, path.length_m):
                raise ConfigError(f"StopsTrajectory: a stop at {stop.arc_length_m} m is not "
                                  "at the start of a leg")
            self.turn_from[j] = stop.heading_rad
            self.turn_by[j] = stop.turn_rad
            turns_s[j] = turn_duration_s(stop.turn_rad, max_yaw_rate_radps,
                                         max_yaw_accel_radps2)
        self.turns_s = turns_s
        super().__init__(path, LegsProfile([leg.length_m for leg in path.legs], list(turns_s),
                                           speed_mps, max_accel_mps2))
        self._start_tangent, self._end_tangent = path.tangent_angles()

    def _derivatives(self, t_s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        prof = self.profile
        s = prof.evaluate(t_s)
        which = prof.leg_of(np.clip(t_s, 0.0, self.duration_s))
        local = s[0] - prof.leg_offsets_m[which]
        return _time_derivatives(self.path.evaluate_legs(local, which), s)

    def _heading(self, t_s: np.ndarray, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        prof = self.profile
        phi = heading_from_derivatives(x, y)
        rest = np.hypot(x[1], y[1]) <= _REST_SPEED_MPS
        if not np.any(rest):
            return phi
        which = prof.leg_of(t_s)
        start = prof.leg_starts_s[which]
        dur = self.turns_s[which]
        # at rest: turning before the leg, else at its start or at its end
        middle = start + np.array([leg.duration_s for leg in prof.legs])[which] / 2
        at_end = t_s > middle
        tangent = np.where(at_end, self._end_tangent[which], self._start_tangent[which])
        turning = (t_s < start) & (dur > 0)
        safe = np.where(dur > 0, dur, 1.0)
        sig = smoothstep((t_s - (start - dur)) / safe)
        delta = self.turn_by[which]
        turn = np.stack([wrap_angle(self.turn_from[which] + delta * sig[0])]
                        + [delta * sig[k] / safe**k for k in (1, 2, 3)])
        held = np.stack([tangent] + [np.zeros_like(tangent)] * 3)
        phi = phi.copy()
        for k in range(4):
            phi[k] = np.where(rest, np.where(turning, turn[k], held[k]), phi[k])
        return phi
