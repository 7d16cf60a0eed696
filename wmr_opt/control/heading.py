"""The heading target of the law and its blend into the reference heading at low speed.

Above the blend speed the target is ``Psi = atan2(p2, p1)`` (docs/equations.md §2). As
``|p|`` falls towards the guard ``p_min`` the direction of ``p`` stops meaning anything,
so the target blends into the reference heading ``phi_r``: the direction vectors are
mixed, ``D = w p + (1 - w) |p| (cos phi_r, sin phi_r)``, and ``Psi = atan2(D2, D1)``, with
``w`` the quintic smoothstep of ``(|p| - p_min) / (scale - p_min)`` (C2: ``w``, ``w'`` and
``w''`` are continuous, 0 at ``|p| <= p_min`` and 1 at ``|p| >= scale``). ``Psi'`` and
``Psi''`` are CasADi derivatives of that expression (docs/equations.md §6).
"""

from __future__ import annotations

from functools import cache

import casadi as ca


def smoothstep5(x: ca.SX) -> ca.SX:
    """Quintic smoothstep ``6 x^5 - 15 x^4 + 10 x^3`` of ``x`` clamped to [0, 1] (C2)."""
    c = ca.if_else(x < 0.0, 0.0, ca.if_else(x > 1.0, 1.0, x))
    return c * c * c * (c * (6.0 * c - 15.0) + 10.0)


def blend_weight(p_norm: ca.SX, scale: ca.SX, p_min: ca.SX) -> ca.SX:
    """Weight ``w`` of the direction of ``p`` in the heading target (1 = today's law).

    Parameters
    ----------
    p_norm : casadi.SX
        ``|p|`` [m/s] (already guarded: ``>= p_min``).
    scale : casadi.SX
        Blend speed [m/s]; ``<= 0`` gives ``w = 1`` everywhere.
    p_min : casadi.SX
        Guard on ``|p|`` [m/s]; ``w = 0`` at and below it.

    Returns
    -------
    casadi.SX
        ``w`` in [0, 1].
    """
    x = (p_norm - p_min) / ca.fmax(scale - p_min, 1e-300)
    return ca.if_else(scale > 0, smoothstep5(x), 1.0)


@cache
def plain_heading() -> ca.Function:
    """``Psi, Psi', Psi'', fp`` of ``P, P', P''``: today's ``atan2`` target (no blend)."""
    P, Pd, Pdd = ca.SX.sym("P", 2), ca.SX.sym("Pd", 2), ca.SX.sym("Pdd", 2)
    psi_P = ca.atan2(P[1], P[0])
    psid_P = ca.jtimes(psi_P, P, Pd)
    psidd_P = ca.jtimes(psid_P, ca.vertcat(P, Pd), ca.vertcat(Pd, Pdd))
    fp_P = ca.jtimes(ca.norm_2(P), P, Pd)
    return ca.Function("heading", [P, Pd, Pdd], [psi_P, psid_P, psidd_P, fp_P])


@cache
def blended_heading() -> ca.Function:
    """``Psi, Psi', Psi''`` of the blended target (see the module docstring).

    Inputs ``P[2], P'[2], P''[2]`` (the guarded commanded velocity and its derivatives,
    [m/s], [m/s^2], [m/s^3]), ``phr[3]`` (``phi_r`` [rad] and its first two derivatives),
    ``scale`` and ``p_min`` [m/s].
    """
    P, Pd, Pdd = ca.SX.sym("P", 2), ca.SX.sym("Pd", 2), ca.SX.sym("Pdd", 2)
    phr = ca.SX.sym("phr", 3)
    scale, p_min = ca.SX.sym("scale"), ca.SX.sym("p_min")
    w = blend_weight(ca.norm_2(P), scale, p_min)
    D = w * P + (1.0 - w) * ca.norm_2(P) * ca.vertcat(ca.cos(phr[0]), ca.sin(phr[0]))
    psi = ca.atan2(D[1], D[0])
    z, zd, zdd = ca.vertcat(P, phr[0]), ca.vertcat(Pd, phr[1]), ca.vertcat(Pdd, phr[2])
    psid = ca.jtimes(psi, z, zd)
    psidd = ca.jtimes(psid, ca.vertcat(z, zd), ca.vertcat(zd, zdd))
    return ca.Function("blended_heading", [P, Pd, Pdd, phr, scale, p_min], [psi, psid, psidd])
