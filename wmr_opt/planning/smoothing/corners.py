"""Corner turns of a tangent chain: clothoid geometry, lead-in clothoids and lengths.

Shared by the chain construction (:mod:`~wmr_opt.planning.smoothing.tangent_circles`)
and its scalar length (:mod:`~wmr_opt.planning.smoothing.chain_length`), so both
compute every turn by the same operations.
"""

from __future__ import annotations

import math
from functools import lru_cache

from wmr_opt.planning.smoothing.pieces import HalfTurn, half_turn


@lru_cache(maxsize=64)
def full_turn(radius_m: float, rate_per_m2: float) -> HalfTurn:
    """:func:`~wmr_opt.planning.smoothing.pieces.half_turn` of a chain's radius, cached.

    Parameters
    ----------
    radius_m : float
        Arc radius [m].
    rate_per_m2 : float
        ``|d kappa / ds|`` [1/m^2].

    Returns
    -------
    HalfTurn
        The same (frozen) value ``half_turn(radius_m, rate_per_m2)`` returns.
    """
    return half_turn(radius_m, rate_per_m2)


def sequential_sum(values: list[float]) -> float:
    """Sum of ``values`` added left to right in double precision (``sum`` of Python 3.11).

    Parameters
    ----------
    values : list of float
        The terms (lengths [m]).

    Returns
    -------
    float
        The sum, independent of the terms' float types and of the Python version.
    """
    total = 0.0
    for v in values:
        total += float(v)
    return total


class _BackwardArcError(Exception):
    """A corner circle would be travelled backwards: the neighbouring arcs clear it."""

    def __init__(self, index: int) -> None:
        super().__init__(index)
        self.index = index


def corner_geometry(radius_m: float, rate_per_m2: float, sweep_rad: float,
                    full: HalfTurn | None = None) -> tuple[HalfTurn, float, float]:
    """The clothoids of a corner turn by ``sweep_rad`` that stays outside a disk.

    The turn stays outside the disk of ``radius_m`` about a centre. A turn of at least
    the two full clothoids' turn is clothoid, arc on the circle, clothoid; a smaller
    one is two clothoids of the same rate meeting at a peak curvature
    ``sqrt(rate sweep) < 1 / radius``, the peak touching the circle from outside (the
    curve stays outside its peak's osculating disk, which contains the circle's).

    Parameters
    ----------
    radius_m : float
        Circle radius [m].
    rate_per_m2 : float
        ``|d kappa / ds|`` [1/m^2] (``inf``: an arc on the circle, no clothoids).
    sweep_rad : float
        The turn [rad], >= 0.
    full : HalfTurn, optional
        ``half_turn(radius_m, rate_per_m2)`` if already computed.

    Returns
    -------
    half, tangency, offset
        The clothoid of each end; the distance from the centre to the lines [m]; and
        how far before the centre's foot on a line the turn starts [m].
    """
    full = full if full is not None else half_turn(radius_m, rate_per_m2)
    if sweep_rad >= 2.0 * full.turn or full.length == 0.0:
        return full, full.y_centre, full.x_centre
    if sweep_rad <= 0.0:
        return half_turn(radius_m, math.inf), radius_m, 0.0
    peak_radius = 1.0 / math.sqrt(rate_per_m2 * sweep_rad)
    half = half_turn(peak_radius, rate_per_m2)
    shift = peak_radius - radius_m  # the peak's centre lies this far beyond the circle's
    return (half, half.y_centre - shift * math.cos(sweep_rad / 2),
            half.x_centre + shift * math.sin(sweep_rad / 2))


def _short_lead_half(full: HalfTurn, rate_per_m2: float, sweep_rad: float) -> HalfTurn:
    """The lead-in clothoid of a turn by ``sweep_rad`` [rad] smaller than ``full.turn``.

    The turn starts on an arc of radius ``1 / sqrt(2 rate sweep)`` (>= ``full.radius``)
    at the start point and is the one clothoid from there to curvature 0, whose turn is
    ``sweep_rad``; ``full`` for larger (or vanishing) turns.
    """
    if sweep_rad >= full.turn or sweep_rad <= 1e-9:
        return full
    return half_turn(1.0 / math.sqrt(2.0 * rate_per_m2 * sweep_rad), rate_per_m2)


def _turn_length(half: HalfTurn, sweep: float, ends: int) -> float:
    """Length of a turn of ``sweep`` [rad] with clothoids at ``ends`` (1 or 2) ends [m]."""
    return ends * half.length + half.radius * max(sweep - ends * half.turn, 0.0)


def _lead_too_short(sweep_rad: float, half: HalfTurn, full: HalfTurn) -> bool:
    """A lead turn of ``sweep_rad`` [rad] is smaller than its clothoid ``half``'s turn.

    A short lead-in's clothoid (not ``full``) is made to turn by the sweep, which the
    converged chain matches to rounding.
    """
    return sweep_rad < (full.turn if half is full else half.turn - 1e-9)


def _chain_length(lead_in: tuple[float, float] | None, lead_out: tuple[float, float] | None,
                  dirs: list[float], lam: list[float], sweeps: list[float],
                  geo: list[tuple[HalfTurn, float, float]], full: HalfTurn,
                  lead_half: HalfTurn | None = None) -> float | None:
    """Length of a converged tangent chain without building its pieces [m].

    ``lead_half`` is the lead-in's clothoid (default ``full``).
    """
    total = sequential_sum(lam) + sequential_sum(
        [_turn_length(g[0], sw, 2) for g, sw in zip(geo, sweeps, strict=True)])
    leads = []
    if lead_in is not None:
        leads.append((lead_in[1] * (dirs[0] - lead_in[0]) % (2 * math.pi),
                      lead_half or full))
    if lead_out is not None:
        leads.append(((lead_out[1] * (lead_out[0] - dirs[-1])) % (2 * math.pi), full))
    for sweep, half in leads:
        if _lead_too_short(sweep, half, full):
            return None
        total += _turn_length(half, sweep, 1)
    return total
