"""Actuator limits: symmetric saturation of the wheel torques (CasADi and NumPy)."""

from __future__ import annotations

import casadi as ca
import numpy as np


def saturate_expr(value: ca.SX, limit: ca.SX) -> ca.SX:
    """Clamp ``value`` to ``[-limit, limit]``; a ``limit`` <= 0 means no limit."""
    clamped = ca.fmin(ca.fmax(value, -limit), limit)
    return ca.if_else(limit > 0, clamped, value)


def saturate(value: np.ndarray, limit: np.ndarray | float) -> np.ndarray:
    """NumPy twin of :func:`saturate_expr`."""
    limit = np.asarray(limit, dtype=float)
    return np.where(limit > 0, np.clip(value, -np.abs(limit), np.abs(limit)), value)
