"""The paper's claims beside what this run measured, and why they differ.

Each row quotes the paper, gives our number from the run's stages (the nominal run, the
printed law simulated as printed, the calibration) and says why the two differ; the
misprints of the control law follow, with the correction the toolkit implements
(``docs/equations.md`` §5 has the full argument).
"""

from __future__ import annotations

import logging
import math
from typing import Any

from wmr_opt.report.run_sections.common import RunView, missing_section, table

logger = logging.getLogger(__name__)

TITLE = "The paper's claims beside ours"

#: The printed law's misprints and what is implemented instead (docs/equations.md §5).
CORRECTIONS: tuple[tuple[str, str, str], ...] = (
    ("Eq. (18), sign of the heading switching term", "u2n = -eta2 [...] sign(s2)",
     "+eta2 (d2max + beta2max |h|) sgn(s2): u2 enters s2' with a minus sign, so the printed "
     "minus pushes s2 away from zero; the paper's own reaching condition (Eq. 17) needs the "
     "plus. Simulated as printed, the law diverges (row above)."),
    ("Eq. (10), heading of p", "Psi = arctan(p2/p1)",
     "Psi = atan2(p2, p1): arctan gives the opposite direction whenever p1 < 0 (half of every "
     "lap) and is undefined at p1 = 0."),
    ("Heading error", "M = Psi - phi",
     "M = wrap(Psi - phi) in (-pi, pi]: Psi jumps by 2 pi once per lap and phi grows without "
     "bound, so the raw difference asks for a full turn."),
    ("Eqs. (1), (3), the drift term", "f(z) = b1 [-lambda sin phi, lambda cos phi, 0]",
     "the centripetal term v w [-sin phi, cos phi, 0]: the constraint force acts on the mass "
     "only (lambda / m, as Eq. 3 writes, not b1 lambda), and lambda = -m v w."),
    ("Eq. (9), switching gain", "(d1max + beta1max) |f|",
     "d1max + beta1max |fp|: the disturbance bound is not multiplied by |fp| (Eq. 8)."),
    ("Eq. (5), speed surface", "sqrt(x'^2 + y'^2) - |p|",
     "the signed speed v - |p|: the two agree moving forwards, but |v| reverses the control "
     "direction when the robot backs up."),
    ("The yaw gain b2", "b / (r (I + Iw / 2c^2)), c undefined",
     "b r / (I r^2 + 2 Iw b^2), from the Lagrange equation (equal for Iw = 0)."),
    ("Units of the simulation", "I = 2 Kgmm^2, R = 200 mm",
     "I = 2 kg m^2 (2 kg mm^2 is a million times too small); R read as the half-track b."),
)


def _mm(v: float | None) -> float:
    return math.nan if v is None else 1e3 * v


def _simulation_rows(sim: dict[str, Any]) -> list[list[object]]:
    ideal, camera = sim["ideal"]["metrics"], sim.get("camera", {}).get("metrics", {})
    after = sim["ideal"]["scenario"]["simulation"]["rms_after_s"]
    settle = ideal.get("t_settle_1mm_s")
    rows = [["\u201cthe platform errors go to zero after about 3 seconds\u201d (Figs. 11-12)",
             "about 3 s",
             f"ideal loop: within 1 mm after {settle:.2f} s, max error after {after:g} s "
             f"{_mm(ideal['max_error_m']):.3g} mm; camera loop: "
             + (f"within 1 mm after {camera['t_settle_1mm_s']:.2f} s, "
                if camera.get("t_settle_1mm_s") is not None else "never within 1 mm, ")
             + f"max error {_mm(camera.get('max_error_m')):.3g} mm"
             if settle is not None else "never within 1 mm",
             "The paper gives the reference only as a figure; ours is a circle starting 2 cm "
             "and 5 deg off the robot. 'Zero' is a residual chattering of sign() switching "
             "against the constant 0.3 N m disturbance; in the camera loop the 1.45 mm "
             "measurement noise sets the floor."]]
    speed = sim.get("speed_after_settling_mps")
    if speed:
        rows.append(["\u201cthe tracking velocity is in the vicinity of 100 mm/s\u201d "
                     "(Figs. 15, 18)", "about 100 mm/s",
                     f"mean {_mm(speed['mean']):.1f} mm/s after {speed['after_s']:g} s "
                     f"(from {_mm(speed['min']):.1f} to {_mm(speed['max']):.1f} mm/s)",
                     "The reference speed is 100 mm/s by our choice of reference; the "
                     "spread is the switching chatter."])
    printed = sim.get("printed_law")
    if printed:
        rows.append(["The control law as printed (Eq. 18)", "tracks (Figs. 11-19)",
                     f"diverges: leaves the {printed['error_bound_m']:g} m error bound at "
                     f"{printed['diverged_at_s']:.2f} s" if printed["diverged"] else
                     f"does not diverge (max error {_mm(printed['max_error_m']):.3g} mm)",
                     "The sign of the heading switching term is misprinted (below); every "
                     "run of this report uses the corrected sign."])
    return rows


def _calibration_rows(vis: dict[str, Any]) -> list[list[object]]:
    rows = []
    err = vis.get("calibration_error_px")
    if err is not None:
        mean = err.get("mean") if isinstance(err, dict) else err
        rows.append(["Table 1: distorted image plane error, mean", "2.1565 px",
                     f"{mean:.3g} px" if isinstance(mean, (int, float)) else str(mean),
                     "Our calibration view is rendered with the paper's camera and "
                     "Gaussian pixel noise of known size, and detected to sub-pixel "
                     "accuracy; the paper's error also holds its detector's and lens's "
                     "errors, which are not known."])
    params = {r["name"]: r for r in vis.get("parameters", [])}
    for name in ("f", "kappa1", "Tz"):
        r = params.get(name)
        if r is None or r.get("paper") is None:
            continue
        rows.append([f"Table 1: {name}", f"{r['paper']:g} {r['unit']}",
                     f"{r['ours']:.4g} ± {r['std']:.2g} {r['unit']} (1 sigma; "
                     f"{r['error_sigma']:+.1f} sigma from the truth)",
                     "Recovered from one rendered view whose truth is Table 1. f and Tz are "
                     "nearly collinear at this tilt, so the paper's three digits of f are "
                     "not supported by one view."])
    return rows


def section(view: RunView) -> dict[str, Any]:
    """The claims table and the misprints of the law.

    Parameters
    ----------
    view : RunView
        The run.

    Returns
    -------
    dict
    """
    sim = view.data("simulate")
    if sim is None:
        return missing_section(view, "simulate", TITLE)
    rows = _simulation_rows(sim)
    vis = view.data("vision")
    if vis is not None:
        rows += _calibration_rows(vis)
    corrections = table(["where", "printed", "implemented, and why"],
                        [list(c) for c in CORRECTIONS])
    summary = [f"- {r[0]}: paper {r[1]}; ours {r[2]}" for r in rows]
    return {"title": TITLE, "anchor": "claims", "template": "run/claims.html",
            "table": table(["the paper says", "paper", "we measure", "why they differ"],
                           rows),
            "corrections": corrections, "summary": summary}
