"""Dominant closed-loop poles and the stability margins with the loop broken at the torques.

The loop transfer at the torque input is ``G(z) = -K (zI - A_z)^{-1} B_z`` (the
negative-feedback convention of python-control). Each torque channel ``u1``, ``u2`` is
broken with the other channel closed (loop-at-a-time margins), and ``both`` scales the two
channels together (docs/equations.md §9.3). Gain margins come from the closed-loop
eigenvalues (the loop has integrators, so python-control's polynomial crossing search is
ill-conditioned at fast sampling); phase margins from python-control's frequency
response on a dense grid up to the Nyquist frequency.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import control as ct
import numpy as np

from wmr_opt.analysis.discrete import closed_loop, delayed_plant, law_gain
from wmr_opt.analysis.linearize import LinearLoop

#: Largest gain factor searched for the upper gain margin (beyond it the margin is inf).
GAIN_SEARCH_LIMIT = 100.0

#: Names of the loops whose margins are reported.
LOOP_NAMES = ("u1", "u2", "both")

#: Frequencies per decade of the phase-margin grid.
_POINTS_PER_DECADE = 400


@dataclass(frozen=True)
class LoopMargins:
    """Poles and margins of one linearised, sampled, delayed loop.

    Attributes
    ----------
    poles_z : numpy.ndarray
        Closed-loop poles in the z-plane, sorted by decreasing modulus.
    spectral_radius : float
        Largest pole modulus (< 1: stable).
    gain_margin : dict of str to float
        Upper gain margin (the factor on the loop gain at which the closed loop goes
        unstable; inf if none up to :data:`GAIN_SEARCH_LIMIT`, 0 if already unstable) per
        loop of :data:`LOOP_NAMES`.
    lower_gain_margin : dict of str to float
        The factor below 1 at which the loop goes unstable (0 if none above 0.01).
    phase_margin_deg : dict of str to float
        Phase margin [deg] of the channels ``u1``, ``u2`` (inf: no gain crossover; NaN if
        the closed loop is unstable).
    crossover_radps : dict of str to float
        The gain-crossover frequency of that phase margin [rad/s].
    """

    poles_z: np.ndarray
    spectral_radius: float
    gain_margin: dict[str, float]
    lower_gain_margin: dict[str, float]
    phase_margin_deg: dict[str, float]
    crossover_radps: dict[str, float]

    @property
    def stable(self) -> bool:
        """Whether every closed-loop pole is inside the unit circle."""
        return self.spectral_radius < 1.0

    @property
    def min_gain_margin(self) -> float:
        """The smallest upper gain margin over :data:`LOOP_NAMES`."""
        return min(self.gain_margin.values())

    def dominant_poles(self, period_s: float, count: int = 4) -> list[dict[str, float]]:
        """The ``count`` poles of largest modulus, with their continuous-time equivalents.

        Parameters
        ----------
        period_s : float
            Update period T [s] (``s = ln(z) / T``).
        count : int
            How many poles (conjugates both listed).

        Returns
        -------
        list of dict
            ``z_re``, ``z_im``, ``z_abs``, ``s_re_1ps`` [1/s], ``s_im_radps`` [rad/s].
        """
        out = []
        for z in self.poles_z[:count]:
            s = np.log(complex(z)) / period_s if z != 0 else complex(-math.inf, 0.0)
            out.append({"z_re": float(z.real), "z_im": float(z.imag), "z_abs": float(abs(z)),
                        "s_re_1ps": float(s.real), "s_im_radps": float(s.imag)})
        return out


def _radius(matrix: np.ndarray) -> float:
    return float(np.max(np.abs(np.linalg.eigvals(matrix))))


def _first_unstable(A: np.ndarray, BK: np.ndarray, grid: np.ndarray) -> float:
    """The factor where ``A + k BK`` first leaves the unit disc along ``grid`` (bisected)."""
    prev = float(grid[0])
    for k in grid[1:]:
        if _radius(A + k * BK) >= 1.0:
            lo, hi = prev, float(k)
            while abs(math.log(hi / lo)) > 1e-4:
                mid = math.sqrt(lo * hi)
                lo, hi = (mid, hi) if _radius(A + mid * BK) < 1.0 else (lo, mid)
            return lo
        prev = float(k)
    return math.nan


def gain_margins(A: np.ndarray, B: np.ndarray, K: np.ndarray) -> tuple[float, float]:
    """Lower and upper gain margins of the discrete loop ``z+ = (A + k B K) z`` about k = 1.

    Parameters
    ----------
    A : numpy.ndarray
        (n, n) the rest of the loop (other channels closed).
    B, K : numpy.ndarray
        (n, m) and (m, n): the broken channel(s), input and law gain.

    Returns
    -------
    lower, upper : float
        The factors below and above 1 at which the loop first goes unstable (scanned
        geometrically to 0.01 and :data:`GAIN_SEARCH_LIMIT`, then bisected to 1e-4
        relative); lower 0 and upper inf where none is found, both 0 if ``A + B K`` is
        unstable.
    """
    BK = B @ K
    if _radius(A + BK) >= 1.0:
        return 0.0, 0.0
    upper = _first_unstable(A, BK, np.geomspace(1.0, GAIN_SEARCH_LIMIT, 81))
    lower = _first_unstable(A, BK, np.geomspace(1.0, 0.01, 81))
    return (0.0 if math.isnan(lower) else lower), (math.inf if math.isnan(upper) else upper)


def phase_margin(siso: ct.StateSpace) -> tuple[float, float]:
    """Phase margin [deg] and its crossover [rad/s] of a discrete SISO loop ``L(z)``.

    The smallest distance, in phase, of ``L(e^{j w T})`` from -1 over the gain crossovers
    ``|L| = 1`` on a dense logarithmic grid up to the Nyquist frequency (python-control
    ``frequency_response``; crossings interpolated linearly in log magnitude).

    Returns
    -------
    pm_deg, crossover_radps : float
        ``inf`` and NaN where ``|L|`` never crosses 1.
    """
    nyquist = math.pi / siso.dt
    lo = 1e-3
    n = int(_POINTS_PER_DECADE * math.log10(nyquist / lo)) + 2
    omega = np.geomspace(lo, nyquist * (1 - 1e-9), n)
    resp = ct.frequency_response(siso, omega)
    value = np.asarray(resp.complex).ravel()
    logmag = np.log(np.abs(value))
    best, where = math.inf, math.nan
    for i in np.nonzero(np.sign(logmag[:-1]) != np.sign(logmag[1:]))[0]:
        f = logmag[i] / (logmag[i] - logmag[i + 1])
        point = value[i] + f * (value[i + 1] - value[i])
        pm = 180.0 - abs(math.degrees(np.angle(point)))  # distance of arg L from +-180 deg
        if pm < best:
            best, where = pm, float(omega[i] + f * (omega[i + 1] - omega[i]))
    return best, where


def _channel_loop(Az: np.ndarray, Bz: np.ndarray, K: np.ndarray, i: int
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(A_i, B_i, K_i)``: channel ``i`` broken, the others closed."""
    others = [j for j in range(Bz.shape[1]) if j != i]
    A_i = Az + Bz[:, others] @ K[others, :]
    return A_i, Bz[:, [i]], K[[i], :]


def loop_margins(loop: LinearLoop) -> LoopMargins:
    """Poles and margins of the sampled, delayed loop (see the module docstring).

    Parameters
    ----------
    loop : LinearLoop
        The linearised loop.

    Returns
    -------
    LoopMargins
        Poles (python-control ``poles`` of the ``feedback`` closed loop) and margins.
    """
    if loop.timing.multirate:
        return _multirate_margins(loop)
    plant = delayed_plant(loop.A, loop.B, loop.timing)
    Az, Bz = np.asarray(plant.A), np.asarray(plant.B)
    K = law_gain(loop)
    poles = np.asarray(closed_loop(loop).poles())
    poles = poles[np.argsort(-np.abs(poles), kind="stable")]
    radius = float(np.max(np.abs(poles)))
    upper, lower, pm, wc = {}, {}, {}, {}
    for i, name in enumerate(("u1", "u2")):
        A_i, B_i, K_i = _channel_loop(Az, Bz, K, i)
        lower[name], upper[name] = gain_margins(A_i, B_i, K_i)
        siso = ct.ss(A_i, B_i, -K_i, np.zeros((1, 1)), plant.dt)
        pm[name], wc[name] = phase_margin(siso) if radius < 1.0 else (math.nan, math.nan)
    lower["both"], upper["both"] = gain_margins(Az, Bz, K)
    return LoopMargins(poles_z=poles, spectral_radius=radius, gain_margin=upper,
                       lower_gain_margin=lower, phase_margin_deg=pm, crossover_radps=wc)


def _multirate_margins(loop: LinearLoop) -> LoopMargins:
    """Poles (per frame period) and gain margins of the kernel's multi-rate loop.

    Phase margins and lower gain margins are not computed for it (NaN).
    """
    from wmr_opt.analysis import multirate

    tick = loop.timing.law_period_s
    poles = multirate.frame_poles(loop, loop.B_nominal, tick)
    upper = {name: multirate.gain_margin(loop, loop.B_nominal, tick, ch)
             for name, ch in (("u1", 0), ("u2", 1), ("both", None))}
    nan = {name: math.nan for name in LOOP_NAMES}
    return LoopMargins(poles_z=poles, spectral_radius=float(np.max(np.abs(poles))),
                       gain_margin=upper, lower_gain_margin=dict(nan),
                       phase_margin_deg={"u1": math.nan, "u2": math.nan},
                       crossover_radps={"u1": math.nan, "u2": math.nan})


def meets_gain_margin(loop: LinearLoop, required: float, checks: int = 6) -> bool:
    """Whether the loop is stable for every gain factor in ``[1, required]`` on each loop.

    A fast test for the borders: the factors are checked on a geometric grid of
    ``checks`` points from 1 to ``required`` for ``u1``, ``u2`` and ``both``.

    Parameters
    ----------
    loop : LinearLoop
        The linearised loop.
    required : float
        The gain margin asked for (>= 1; 1 asks for stability only).
    checks : int
        Grid points per loop.
    """
    if loop.timing.multirate:
        from wmr_opt.analysis import multirate

        tl = multirate.tick_loop(loop, loop.B_nominal, loop.timing.law_period_s)
        grid = np.geomspace(1.0, max(required, 1.0), checks)
        gains = [np.array([k, k]) for k in grid]
        gains += [np.array([k, 1.0]) for k in grid[1:]] + [np.array([1.0, k]) for k in grid[1:]]
        return all(multirate.radius(tl, gain=g) < 1.0 for g in gains)
    plant = delayed_plant(loop.A, loop.B, loop.timing)
    Az, Bz = np.asarray(plant.A), np.asarray(plant.B)
    K = law_gain(loop)
    if _radius(Az + Bz @ K) >= 1.0:
        return False
    if required <= 1.0:
        return True
    grid = np.geomspace(1.0, required, checks)[1:]
    loops = [_channel_loop(Az, Bz, K, i) for i in range(Bz.shape[1])] + [(Az, Bz, K)]
    return all(_radius(A_i + k * (B_i @ K_i)) < 1.0 for A_i, B_i, K_i in loops for k in grid)
