"""Actuator limits: symmetric saturation of the wheel torques, as a CasADi expression."""

from __future__ import annotations

import casadi as ca


def saturate_expr(value: ca.SX, limit: ca.SX) -> ca.SX:
    """Clamp ``value`` to ``[-limit, limit]``; a ``limit`` <= 0 means no limit."""
    clamped = ca.fmin(ca.fmax(value, -limit), limit)
    return ca.if_else(limit > 0, clamped, value)
