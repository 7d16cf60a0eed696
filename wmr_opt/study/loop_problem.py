"""The linear analysis problem of a scenario (:mod:`wmr_opt.analysis`) for its camera loop.

Used by ``wmr-opt analyze`` and the run's camera-loop stage; it sits above both the
simulator's scenario and the analysis, which do not import each other.
"""

from __future__ import annotations

from typing import Any

from wmr_opt.errors import ConfigError


def motion_of(scenario: Any) -> Any:
    """The steady motion of the scenario's reference (a circle or a line).

    Raises
    ------
    ConfigError
        For any other reference kind.
    """
    from wmr_opt.analysis.motion import SteadyMotion
    from wmr_opt.sim.references import CircleReference, LineReference

    spec = scenario.reference_spec
    if isinstance(spec, CircleReference):
        sign = -1.0 if spec.clockwise else 1.0
        return SteadyMotion(spec.speed_mps, sign / spec.radius_m)
    if isinstance(spec, LineReference):
        return SteadyMotion(spec.speed_mps, 0.0)
    kind = type(spec).__name__.replace("Reference", "").lower()
    raise ConfigError(f"reference.kind: the loop analysis needs steady motion, expected "
                      f'"circle" or "line", got "{kind}"')


def problem_of(scenario: Any) -> tuple[Any, list[str]]:
    """The analysis problem of a scenario, and notes on what it assumes.

    The update period is the camera's (``1 / camera_rate_hz``) with its latency, or, for
    the ideal loop (``camera_rate_hz = 0``), the control period with no latency. With
    ``predict`` the law runs every control period on the estimate carried between frames,
    as the simulator's kernel runs it.
    """
    from wmr_opt.analysis.motion import LoopTiming
    from wmr_opt.analysis.problem import LoopProblem

    notes = []
    meas, est = scenario.measurement, scenario.estimator
    if meas.camera:
        # with predict the kernel re-runs the law every control period on the carried
        # estimate: that multi-rate loop is what is analysed (analysis.multirate)
        law_period = scenario.controller.control_period_s if est.predict else 0.0
        timing = LoopTiming(1.0 / meas.camera_rate_hz, meas.latency_s, est.predict,
                            law_period)
        h = scenario.controller.control_period_s
        if abs(meas.latency_s / h - round(meas.latency_s / h)) > 1e-6:
            notes.append(f"measurement.latency_s: the simulator rounds {meas.latency_s:g} s "
                         f"to the control period ({round(meas.latency_s / h) * h:g} s); the "
                         f"analysis uses {meas.latency_s:g} s")
        if abs(1.0 / (meas.camera_rate_hz * h) - round(1.0 / (meas.camera_rate_hz * h))) > 1e-6:
            notes.append("measurement.camera_rate_hz: the simulator rounds each frame's "
                         "exposure to the control period (a jitter of up to half a period); "
                         "the analysis uses the exact frame period")
        if est.kind != "ideal":
            notes.append(f'estimator.kind = "{est.kind}" is analysed as "ideal" (the exact '
                         f"state of each frame, delayed)")
        if meas.position_noise_mm not in (0, 0.0) or meas.heading_noise_deg > 0:
            notes.append("measurement noise is left out of the linear analysis")
    else:
        timing = LoopTiming(scenario.controller.control_period_s, 0.0, False)
        notes.append(f"measurement.camera_rate_hz = 0 (the ideal loop): analysed at the "
                     f"control period T = {timing.period_s:g} s with no latency")
    if any(a != 0 for a in scenario.disturbance.amplitude_Nm):
        notes.append("the sinusoidal disturbance is left out (steady motion needs a "
                     "constant one)")
    return LoopProblem(scenario.controller, scenario.nominal, scenario.uncertainty,
                       motion_of(scenario), timing), notes
