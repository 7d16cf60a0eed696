"""The arrival mode of the law: holding the goal pose once the reference has stopped.

When the reference has stopped (``t >= duration_s``) and the robot is within
``arrival_heading_tol_rad`` of the goal heading and ``arrival_position_tol_m`` of the line
through the goal along it, the two surfaces are redefined for holding the pose
(docs/equations.md §6.2):

* speed: ``s1 = v - p . h`` with ``h = (cos phi, sin phi)``, a *signed* speed target, so
  the robot may back up to the goal instead of turning round to drive forwards to it;
* heading: ``s2 = (phi_r' - omega) + rho wrap(phi_r - phi)``, the reference heading in
  place of ``atan2(p)``;

and both switch inside boundary layers no thinner than the tolerances give
(``min(gamma) * position_tol`` and ``rho * heading_tol``), so the law holds the pose
without chattering. The control terms have the same structure as the tracking law's.
"""

from __future__ import annotations

import casadi as ca

from wmr_opt.model.angles import wrap_angle


def arrival_flags(q: ca.SX, ref: ca.SX, position_tol: ca.SX, heading_tol: ca.SX
                  ) -> tuple[ca.SX, ca.SX]:
    """Whether the law holds the goal pose, and whether the robot has arrived.

    The law holds the pose where the reference has stopped, the heading is within
    ``heading_tol`` of ``phi_r`` and the error *across* ``phi_r`` within ``position_tol``:
    the error along the heading is what the hold mode corrects itself (its signed speed
    target), so a push along the heading does not throw the law out of the mode. The robot
    has arrived where, in addition, the whole position error is within ``position_tol``.

    Parameters
    ----------
    q : casadi.SX
        State ``[x, y, phi, v, omega]`` [m, m, rad, m/s, rad/s].
    ref : casadi.SX
        Reference inputs (:data:`wmr_opt.control.smc.REFERENCE_NAMES`).
    position_tol, heading_tol : casadi.SX
        Tolerances [m], [rad]; 0 disables the mode (the comparisons are strict).

    Returns
    -------
    tuple of casadi.SX
        ``(hold, arrived)``, each 0 or 1.
    """
    ex, ey = q[0] - ref[0], q[1] - ref[4]
    across = ca.fabs(-ex * ca.sin(ref[8]) + ey * ca.cos(ref[8]))
    heading_err = ca.fabs(wrap_angle(ref[8] - q[2]))
    hold = ca.logic_and(ca.logic_and(ref[11] > 0.5, across < position_tol),
                        heading_err < heading_tol)
    return hold, ca.logic_and(hold, ca.sqrt(ex * ex + ey * ey) < position_tol)


def hold_surfaces(q: ca.SX, p: ca.SX, vt_dot: ca.SX, ref: ca.SX, rho: ca.SX
                  ) -> dict[str, ca.SX]:
    """Surfaces of the arrival mode and the feed-forward terms of their control.

    Parameters
    ----------
    q : casadi.SX
        State [m, m, rad, m/s, rad/s].
    p : casadi.SX
        Commanded velocity ``p`` [m/s].
    vt_dot : casadi.SX
        Time derivative of the signed speed target ``p . h`` [m/s^2] (CasADi, along the
        model).
    ref : casadi.SX
        Reference inputs; ``ref[8:11]`` are ``phi_r`` and its first two derivatives.
    rho : casadi.SX
        Heading-surface gain [1/s].

    Returns
    -------
    dict of str to casadi.SX
        ``s1`` [m/s], ``fp`` (the speed target's derivative) [m/s^2], ``s2`` [rad/s],
        ``h`` (the heading feed-forward ``phi_r'' + rho (phi_r' - omega)``) [rad/s^2] and
        ``M`` (``wrap(phi_r - phi)``) [rad].
    """
    v, w = q[3], q[4]
    M = wrap_angle(ref[8] - q[2])
    return {"s1": v - signed_speed_target(q, p), "fp": vt_dot, "s2": (ref[9] - w) + rho * M,
            "h": ref[10] + rho * (ref[9] - w), "M": M}


def signed_speed_target(q: ca.SX, p: ca.SX) -> ca.SX:
    """``p . (cos phi, sin phi)`` [m/s]: the arrival mode's signed speed target."""
    return p[0] * ca.cos(q[2]) + p[1] * ca.sin(q[2])
