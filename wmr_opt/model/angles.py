"""Angle wrapping shared by the control law (CasADi) and the figures (NumPy).

One formula, ``a - 2 pi ceil((a - pi) / (2 pi))``, without trigonometry, so that the
generated C of the sliding-mode law stays a handful of arithmetic operations.
"""

from __future__ import annotations

import math
from typing import TypeVar

import casadi as ca
import numpy as np

AngleT = TypeVar("AngleT", float, np.ndarray, ca.SX, ca.MX, ca.DM)

_CASADI_TYPES = (ca.SX, ca.MX, ca.DM)


def wrap_angle(angle: AngleT) -> AngleT:
    """Wrap an angle to the interval (-pi, pi].

    Computes ``a - 2 pi ceil((a - pi) / (2 pi))``: ``-pi`` maps to ``pi``, ``pi`` stays
    ``pi`` and odd multiples of ``pi`` map to ``pi``. For large ``|a|`` (tens of turns) the
    product ``2 pi k`` is inexact and the result may leave the interval by rounding of order
    ``|a| * eps``.

    Parameters
    ----------
    angle : float, numpy.ndarray, casadi.SX, casadi.MX or casadi.DM
        Angle(s) [rad]; CasADi values give a CasADi expression of the same type.

    Returns
    -------
    float, numpy.ndarray, casadi.SX, casadi.MX or casadi.DM
        The wrapped angle(s) [rad], in (-pi, pi].
    """
    ceil = ca.ceil if isinstance(angle, _CASADI_TYPES) else np.ceil
    return angle - 2.0 * math.pi * ceil((angle - math.pi) / (2.0 * math.pi))
