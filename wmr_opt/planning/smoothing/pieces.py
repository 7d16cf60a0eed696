"""Line, arc and clothoid pieces of a repaired path, and their sampling into a quintic path.

A clothoid (Euler spiral) piece has a curvature that changes linearly with arc length;
its points are Fresnel integrals (:func:`scipy.special.fresnel`). Joining lines and
arcs through clothoids makes the curvature continuous (G2) with a bounded
``|d kappa / ds|`` (:func:`half_turn`). Both repairs (:mod:`~wmr_opt.planning.smoothing.fillet` and
:mod:`~wmr_opt.planning.smoothing.tangent_circles`) build a chain of :class:`Piece`
objects; :func:`pieces_path` samples it at uniform arc length and fits the C4 quintic
:class:`~wmr_opt.trajectory.ArcLengthPath` through the samples.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from wmr_opt.trajectory import ArcLengthPath


def left_normal(v: np.ndarray) -> np.ndarray:
    """``v`` turned 90 degrees counter-clockwise.

    Parameters
    ----------
    v : numpy.ndarray
        ``(2,)`` vector.

    Returns
    -------
    numpy.ndarray
        ``(2,)`` vector ``(-v_y, v_x)``, of the same length.
    """
    return np.array([-v[1], v[0]])


@dataclass(frozen=True)
class Piece:
    """A line (curvature 0), circular arc or clothoid of a repaired path.

    Attributes
    ----------
    start : numpy.ndarray
        ``(2,)`` start point [m].
    direction : numpy.ndarray
        ``(2,)`` unit tangent at the start.
    length : float
        Arc length [m].
    signed_curvature : float
        Curvature at the start [1/m], positive turning counter-clockwise; 0 for a line.
    curvature_rate : float
        ``d kappa / ds`` [1/m^2]: 0 for a line or an arc, else a clothoid.
    """

    start: np.ndarray
    direction: np.ndarray  # unit tangent at start
    length: float
    signed_curvature: float
    curvature_rate: float = 0.0

    @property
    def end_curvature(self) -> float:
        """Signed curvature at the end [1/m]."""
        return self.signed_curvature + self.curvature_rate * self.length

    def turn(self, s: float | np.ndarray) -> float | np.ndarray:
        """Heading change from the start to arc length ``s`` [rad]."""
        return self.signed_curvature * s + 0.5 * self.curvature_rate * s * s

    def end(self) -> np.ndarray:
        """End point, ``(2,)`` [m]."""
        return self.at(np.array([self.length]))[0]

    def at(self, s: np.ndarray) -> np.ndarray:
        """Points at arc lengths ``s`` [m] from the start, ``(n, 2)`` [m]."""
        if self.curvature_rate != 0.0:
            return self.start + _clothoid_offsets(self.direction, self.signed_curvature,
                                                  self.curvature_rate, np.asarray(s))
        if self.signed_curvature == 0.0:
            return self.start + s[:, None] * self.direction
        k = self.signed_curvature
        ang = k * s
        left = left_normal(self.direction)
        return (self.start + (np.sin(ang) / k)[:, None] * self.direction
                + ((1.0 - np.cos(ang)) / k)[:, None] * left)


def _clothoid_offsets(direction: np.ndarray, kappa0: float, rate: float,
                      s: np.ndarray) -> np.ndarray:
    """Offsets from its start of a clothoid's points at arc lengths ``s``, ``(n, 2)`` [m].

    The heading is ``a0 + kappa0 s + rate s^2 / 2``; completing the square,
    ``a0 - kappa0^2 / (2 rate) + rate u^2 / 2`` with ``u = s + kappa0 / rate``, so the
    position is a difference of Fresnel integrals at ``u sqrt(|rate| / pi)``.
    """
    from scipy.special import fresnel

    scale = math.sqrt(math.pi / abs(rate))
    sign = math.copysign(1.0, rate)
    u0 = kappa0 / rate
    a = math.atan2(direction[1], direction[0]) - kappa0 * kappa0 / (2.0 * rate)
    s_t, c_t = fresnel((s + u0) / scale)
    s_0, c_0 = fresnel(u0 / scale)
    local = scale * ((c_t - c_0) + 1j * sign * (s_t - s_0)) * complex(math.cos(a), math.sin(a))
    return np.column_stack([local.real, local.imag])


def rotate(v: np.ndarray, angle_rad: float) -> np.ndarray:
    """``v`` rotated counter-clockwise by ``angle_rad``.

    Parameters
    ----------
    v : numpy.ndarray
        ``(2,)`` vector.
    angle_rad : float
        Rotation [rad].

    Returns
    -------
    numpy.ndarray
        ``(2,)`` rotated vector.
    """
    c, s = math.cos(angle_rad), math.sin(angle_rad)
    return np.array([c * v[0] - s * v[1], s * v[0] + c * v[1]])


@dataclass(frozen=True)
class HalfTurn:
    """A clothoid from curvature 0 to ``1 / radius``, in the frame of its start.

    The clothoid starts at the origin heading along +x and turns left. The circle of
    ``radius`` it ends tangent to has its centre at ``(x_centre, y_centre)``: a line
    entering such a turn is tangent to the circle of radius ``y_centre`` about that
    centre, the clothoid starting ``x_centre`` before the point of tangency.

    Attributes
    ----------
    radius : float
        Radius of the arc the clothoid leads into [m].
    length : float
        Clothoid length [m] (0 without a rate bound).
    rate : float
        ``|d kappa / ds|`` along it [1/m^2] (``inf`` without a rate bound).
    turn : float
        Heading change over the clothoid [rad], ``length / (2 radius)``.
    x_centre, y_centre : float
        The arc's centre in the clothoid's start frame [m]; ``y_centre >= radius``.
    """

    radius: float
    length: float
    rate: float
    turn: float
    x_centre: float
    y_centre: float


def half_turn(radius_m: float, rate_per_m2: float, length_m: float | None = None) -> HalfTurn:
    """The clothoid leading from a line into an arc of ``radius_m`` at ``rate_per_m2``.

    Parameters
    ----------
    radius_m : float
        Arc radius [m], > 0.
    rate_per_m2 : float
        ``|d kappa / ds|`` [1/m^2]; ``inf`` gives a clothoid of length 0 (a curvature
        step, the arc touching the line).
    length_m : float, optional
        Clothoid length [m] instead of ``1 / (radius rate)`` (the rate follows).

    Returns
    -------
    HalfTurn
        Its length, turn and the arc centre in its start frame.
    """
    if length_m is None:
        length_m = 0.0 if math.isinf(rate_per_m2) else 1.0 / (radius_m * rate_per_m2)
    if length_m <= 0.0:
        return HalfTurn(radius_m, 0.0, math.inf, 0.0, 0.0, radius_m)
    from scipy.special import fresnel

    rate = 1.0 / (radius_m * length_m)
    scale = math.sqrt(math.pi / rate)
    s_end, c_end = fresnel(length_m / scale)  # the clothoid's end, from its start
    tau = length_m / (2.0 * radius_m)
    return HalfTurn(radius_m, length_m, rate, tau,
                    float(scale * c_end - radius_m * math.sin(tau)),
                    float(scale * s_end + radius_m * math.cos(tau)))


def turn_pieces(start: np.ndarray, direction: np.ndarray, sign: float, half: HalfTurn,
                sweep_rad: float, lead_in: bool = True, lead_out: bool = True
                ) -> list[Piece]:
    """Clothoid, arc, clothoid turning by ``sweep_rad`` from ``start`` along ``direction``.

    Parameters
    ----------
    start : numpy.ndarray
        ``(2,)`` start point [m].
    direction : numpy.ndarray
        ``(2,)`` unit tangent at the start.
    sign : float
        +1 turning counter-clockwise, -1 clockwise.
    half : HalfTurn
        The clothoid of each transition.
    sweep_rad : float
        Total heading change [rad], >= the clothoids' turns.
    lead_in, lead_out : bool
        Begin (end) with the clothoid from (to) curvature 0; without it the turn begins
        (ends) on the arc.

    Returns
    -------
    list of Piece
        The pieces of positive length, connected end to start.
    """
    k = sign / half.radius
    rate = sign * half.rate if half.length > 0 else 0.0
    arc = sweep_rad - half.turn * (int(lead_in) + int(lead_out))
    pieces: list[Piece] = []
    point, heading = np.asarray(start, dtype=float), np.asarray(direction, dtype=float)
    parts = ([(0.0, rate, half.length)] if lead_in else []) + [(k, 0.0, half.radius * arc)] \
        + ([(k, -rate, half.length)] if lead_out else [])
    for kappa0, kappa_rate, length in parts:
        if length <= 0.0:
            continue
        piece = Piece(point, heading, length, kappa0, kappa_rate)
        pieces.append(piece)
        point, heading = piece.end(), rotate(heading, float(piece.turn(piece.length)))
    return pieces


def _end_direction(piece: Piece) -> np.ndarray:
    return rotate(piece.direction, float(piece.turn(piece.length)))


def pieces_path(pieces: list[Piece], goal: np.ndarray, spacing_m: float) -> ArcLengthPath:
    """Sample lines and arcs at uniform arc length and fit the quintic path.

    Parameters
    ----------
    pieces : list of Piece
        Consecutive pieces (pieces of zero length are skipped).
    goal : numpy.ndarray
        ``(2,)`` end point [m]; the last sample is set to it exactly.
    spacing_m : float
        Largest arc-length spacing of the samples [m] (at least 8 samples).

    Returns
    -------
    ArcLengthPath
        The quintic fit, with the first and last pieces' tangent and curvature vector
        as end derivatives.
    """
    pieces = [p for p in pieces if p.length > 0.0] or pieces[:1]
    lengths = np.array([p.length for p in pieces])
    total = float(lengths.sum())
    n = max(8, int(math.ceil(total / spacing_m)) + 1)
    s = np.linspace(0.0, total, n)
    edges = np.concatenate([[0.0], np.cumsum(lengths)])
    which = np.clip(np.searchsorted(edges, s, side="right") - 1, 0, len(pieces) - 1)
    out = np.empty((n, 2))
    for j, piece in enumerate(pieces):
        sel = which == j
        if np.any(sel):
            out[sel] = piece.at(np.clip(s[sel] - edges[j], 0.0, piece.length))
    out[-1] = goal  # end exactly at the goal
    first, last = pieces[0], pieces[-1]
    ends = (first.direction, first.signed_curvature * left_normal(first.direction),
            _end_direction(last), last.end_curvature * left_normal(_end_direction(last)))
    return ArcLengthPath(s, out, end_derivatives=ends)
