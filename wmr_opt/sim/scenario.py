"""Scenarios: the TOML description of a simulation, read strictly into plain values.

A scenario has the tables ``[robot]``, ``[nominal]``, ``[uncertainty]``, ``[controller]``,
``[reference]``, ``[initial]``, ``[disturbance]``, ``[simulation]`` and ``[samples]``; all
keys are optional and unknown keys are errors (see the README and ``studies/paper.toml``).
Degrees appear only here, in keys ending ``_deg``; everything returned is SI.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from wmr_opt.config import Table, load_toml
from wmr_opt.control.smc import ACCEL_ESTIMATES, HEADING_SWITCH, SMCConfig
from wmr_opt.errors import ConfigError, SimulationError
from wmr_opt.model.params import PARAMETER_NAMES, PlantBatch, RobotParams, UncertaintyBox
from wmr_opt.sim.batch import BatchResult, simulate_batch, substeps
from wmr_opt.trajectory import (
    CircleTrajectory,
    FigureEightTrajectory,
    LineTrajectory,
    Trajectory,
    WaypointTrajectory,
)

_UNITS = {"mass_kg": "kg", "yaw_inertia_kgm2": "kg m^2", "wheel_radius_m": "m",
          "half_track_m": "m", "wheel_inertia_kgm2": "kg m^2"}
REFERENCE_KINDS = ("circle", "line", "figure8", "waypoints", "plan")
SECTIONS = ("robot", "nominal", "uncertainty", "controller", "reference", "initial",
            "disturbance", "simulation", "samples")


@dataclass(frozen=True)
class Scenario:
    """A fully resolved scenario (SI units).

    Attributes
    ----------
    robot : RobotParams
        The true plant (the first sample).
    nominal : RobotParams
        The controller's model.
    uncertainty : UncertaintyBox
        Bounds the controller is designed for, and the box samples are drawn from.
    controller : SMCConfig
        Gains and options.
    reference : Trajectory
        The reference trajectory.
    initial_state : numpy.ndarray
        ``[x_m, y_m, phi_rad, v_mps, w_radps]``.
    disturbance_Nm : tuple of float
        Constant input disturbance of the first sample [N m].
    disturbance_amplitude_Nm : tuple of float
        Amplitude of the sinusoidal disturbance [N m].
    disturbance_frequency_hz : float
        Its frequency [Hz].
    duration_s, step_s, rms_after_s, error_bound_m : float
        Simulation length, RK4 step, start of the RMS window, divergence bound.
    sample_count : int
        Number of samples; more than one draws plants from the box.
    seed : int
        Seed of the sample draw.
    resolved : dict
        The scenario with every default filled in, as written next to outputs.
    """

    robot: RobotParams
    nominal: RobotParams
    uncertainty: UncertaintyBox
    controller: SMCConfig
    reference: Trajectory
    initial_state: np.ndarray
    disturbance_Nm: tuple[float, float]
    disturbance_amplitude_Nm: tuple[float, float]
    disturbance_frequency_hz: float
    duration_s: float
    step_s: float
    rms_after_s: float
    error_bound_m: float
    sample_count: int
    seed: int
    resolved: dict[str, Any] = field(default_factory=dict)

    def plants(self) -> PlantBatch:
        """The plants of the samples: the first is the scenario's robot and disturbance."""
        first = PlantBatch.single(self.robot, self.disturbance_Nm)
        if self.sample_count == 1:
            return first
        rng = np.random.default_rng(self.seed)
        rest = self.uncertainty.sample(self.sample_count - 1, rng, self.nominal)
        return first.concat(rest)

    def controller_parameters(self) -> np.ndarray:
        """The controller's parameter vector (the same for every sample)."""
        return self.controller.parameter_vector(self.nominal, self.uncertainty)

    def run(self, *, record: bool | None = None, backend: str = "auto") -> BatchResult:
        """Simulate the scenario (recording time histories for a single sample by default)."""
        if record is None:
            record = self.sample_count == 1
        return simulate_batch(
            self.reference, self.plants(), self.controller_parameters(), self.initial_state,
            accel_estimate=self.controller.accel_estimate, duration_s=self.duration_s,
            step_s=self.step_s, control_period_s=self.controller.control_period_s,
            rms_after_s=self.rms_after_s,
            disturbance_amplitude_Nm=np.array(self.disturbance_amplitude_Nm),
            disturbance_frequency_hz=self.disturbance_frequency_hz,
            error_bound_m=self.error_bound_m, record=record, backend=backend)


def _robot(table: Table, base: RobotParams | None = None) -> RobotParams:
    base = base or RobotParams()
    values = {}
    for name in PARAMETER_NAMES:
        values[name] = table.number(name, getattr(base, name), unit=_UNITS[name],
                                    minimum=0.0, exclusive=name != "wheel_inertia_kgm2")
    table.finish()
    return RobotParams(**values)


def _reference(table: Table, duration_s: float, base_dir: Path) -> tuple[Trajectory, dict]:
    kind = table.string("kind", "circle", REFERENCE_KINDS)
    spec: dict[str, Any] = {"kind": kind}
    if kind == "circle":
        spec["center_m"] = list(table.vector("center_m", 2, (0.3, 0.9), unit="m"))
        spec["radius_m"] = table.number("radius_m", 0.5, unit="m", minimum=0, exclusive=True)
        spec["speed_mps"] = table.number("speed_mps", 0.1, unit="m/s", minimum=0,
                                         exclusive=True)
        spec["start_angle_deg"] = table.number("start_angle_deg", -90.0, unit="deg")
        spec["clockwise"] = table.boolean("clockwise", False)
        traj: Trajectory = CircleTrajectory(
            tuple(spec["center_m"]), spec["radius_m"], spec["speed_mps"],
            math.radians(spec["start_angle_deg"]), duration_s, spec["clockwise"])
    elif kind == "line":
        spec["start_m"] = list(table.vector("start_m", 2, (0.3, 0.4), unit="m"))
        spec["heading_deg"] = table.number("heading_deg", 0.0, unit="deg")
        spec["speed_mps"] = table.number("speed_mps", 0.1, unit="m/s", minimum=0,
                                         exclusive=True)
        traj = LineTrajectory(tuple(spec["start_m"]), math.radians(spec["heading_deg"]),
                              spec["speed_mps"], duration_s)
    elif kind == "figure8":
        spec["center_m"] = list(table.vector("center_m", 2, (0.0, 0.0), unit="m"))
        spec["amplitude_m"] = table.number("amplitude_m", 0.5, unit="m", minimum=0,
                                           exclusive=True)
        spec["period_s"] = table.number("period_s", 40.0, unit="s", minimum=0, exclusive=True)
        traj = FigureEightTrajectory(tuple(spec["center_m"]), spec["amplitude_m"],
                                     spec["period_s"], duration_s)
    elif kind == "waypoints":
        spec["points_m"] = [list(p) for p in table.points("points_m", min_count=2)]
        spec["speed_mps"] = table.number("speed_mps", 0.1, unit="m/s", minimum=0,
                                         exclusive=True)
        accel = table.raw("max_accel_mps2", None)
        if accel is not None:
            accel = table.number("max_accel_mps2", unit="m/s^2", minimum=0, exclusive=True)
        spec["max_accel_mps2"] = accel
        traj = WaypointTrajectory(np.array(spec["points_m"]), spec["speed_mps"], accel)
    else:  # plan
        from wmr_opt.planning import trajectory_from_map

        map_name = table.string("map")
        map_path = (base_dir / map_name).resolve()
        spec["map"] = str(map_path)
        speed = table.raw("speed_mps", None)
        if speed is not None:
            speed = table.number("speed_mps", unit="m/s", minimum=0, exclusive=True)
        accel = table.raw("max_accel_mps2", None)
        if accel is not None:
            accel = table.number("max_accel_mps2", unit="m/s^2", minimum=0, exclusive=True)
        spec["speed_mps"], spec["max_accel_mps2"] = speed, accel
        if not map_path.is_file():
            raise ConfigError(f"reference.map: no such map file {map_path}")
        traj = trajectory_from_map(map_path, speed_mps=speed, max_accel_mps2=accel)
    table.finish()
    return traj, spec


def load_scenario(path: str | Path) -> Scenario:
    """Read and validate a scenario file.

    Raises
    ------
    ConfigError
        Naming the key and what was expected, for any unknown key or bad value.
    """
    path = Path(path)
    return scenario_from_dict(load_toml(path), base_dir=path.parent)


def scenario_from_dict(data: dict[str, Any], base_dir: Path | None = None) -> Scenario:
    """Build a :class:`Scenario` from a parsed TOML document (see :func:`load_scenario`)."""
    base_dir = base_dir or Path.cwd()
    root = Table(data, "")
    robot = _robot(root.table("robot"))
    nominal = _robot(root.table("nominal"), robot)  # defaults to [robot]

    unc = root.table("uncertainty")
    box = UncertaintyBox(
        mass=unc.number("mass", 0.2, minimum=0, maximum=0.99),
        yaw_inertia=unc.number("yaw_inertia", 0.2, minimum=0, maximum=0.99),
        wheel_radius=unc.number("wheel_radius", 0.02, minimum=0, maximum=0.99),
        half_track=unc.number("half_track", 0.02, minimum=0, maximum=0.99),
        d_max_Nm=unc.vector("d_max_Nm", 2, (0.5, 0.5), unit="N m", minimum=0),
    )
    unc.finish()

    ctl = root.table("controller")
    controller = SMCConfig(
        gamma=ctl.vector("gamma", 2, (5.0, 5.0), unit="1/s", minimum=0, exclusive=True,
                         scalar_ok=True),
        rho=ctl.number("rho", 7.5, unit="1/s", minimum=0, exclusive=True),
        eta=ctl.vector("eta", 2, (7.5, 7.5), minimum=0, exclusive=True, scalar_ok=True),
        boundary_layer=ctl.vector("boundary_layer", 2, (0.0, 0.0), unit="m/s, rad/s",
                                  minimum=0, scalar_ok=True),
        wheel_torque_limit_Nm=ctl.number("wheel_torque_limit_Nm", 0.0, unit="N m", minimum=0),
        d_max_Nm=box.d_max_Nm,
        accel_estimate=ctl.string("accel_estimate", "nominal", ACCEL_ESTIMATES),
        heading_switch=ctl.string("heading_switch", "corrected", HEADING_SWITCH),
        p_min_mps=ctl.number("p_min_mps", 1e-3, unit="m/s", minimum=0, exclusive=True),
        control_period_s=ctl.number("control_period_s", 0.001, unit="s", minimum=0,
                                    exclusive=True),
    )
    ctl.finish()

    sim = root.table("simulation")
    duration = sim.number("duration_s", 20.0, unit="s", minimum=0, exclusive=True)
    step = sim.number("step_s", 0.001, unit="s", minimum=0, exclusive=True)
    rms_after = sim.number("rms_after_s", 5.0, unit="s", minimum=0)
    bound = sim.number("error_bound_m", 5.0, unit="m", minimum=0, exclusive=True)
    try:
        substeps(controller.control_period_s, step)
    except SimulationError:
        raise ConfigError(f"simulation.step_s: expected a step that divides "
                          f"controller.control_period_s = {controller.control_period_s} s, "
                          f"got {step}") from None
    if duration < controller.control_period_s:
        raise ConfigError(f"simulation.duration_s: expected at least one control period "
                          f"({controller.control_period_s} s), got {duration}")
    sim.finish()

    ref_table = root.table("reference")
    reference, ref_spec = _reference(ref_table, duration, base_dir)

    ini = root.table("initial")
    pos = ini.vector("position_m", 2, (0.28, 0.395), unit="m")
    heading = ini.number("heading_deg", 5.0, unit="deg")
    speed = ini.number("speed_mps", 0.0, unit="m/s")
    yaw_rate = ini.number("yaw_rate_radps", 0.0, unit="rad/s")
    ini.finish()

    dist = root.table("disturbance")
    d_const = dist.vector("constant_Nm", 2, (0.0, 0.0), unit="N m")
    d_amp = dist.vector("amplitude_Nm", 2, (0.0, 0.0), unit="N m", minimum=0)
    d_freq = dist.number("frequency_hz", 0.0, unit="Hz", minimum=0)
    dist.finish()

    smp = root.table("samples")
    count = smp.integer("count", 1, minimum=1)
    seed = smp.integer("seed", 0, minimum=0)
    smp.finish()
    root.finish()

    resolved = {
        "robot": {n: getattr(robot, n) for n in PARAMETER_NAMES},
        "nominal": {n: getattr(nominal, n) for n in PARAMETER_NAMES},
        "uncertainty": {"mass": box.mass, "yaw_inertia": box.yaw_inertia,
                        "wheel_radius": box.wheel_radius, "half_track": box.half_track,
                        "d_max_Nm": list(box.d_max_Nm)},
        "controller": {k: v for k, v in controller.to_dict().items() if k != "d_max_Nm"},
        "reference": {k: v for k, v in ref_spec.items() if v is not None},
        "initial": {"position_m": list(pos), "heading_deg": heading, "speed_mps": speed,
                    "yaw_rate_radps": yaw_rate},
        "disturbance": {"constant_Nm": list(d_const), "amplitude_Nm": list(d_amp),
                        "frequency_hz": d_freq},
        "simulation": {"duration_s": duration, "step_s": step, "rms_after_s": rms_after,
                       "error_bound_m": bound},
        "samples": {"count": count, "seed": seed},
    }
    return Scenario(
        robot=robot, nominal=nominal, uncertainty=box, controller=controller,
        reference=reference,
        initial_state=np.array([pos[0], pos[1], math.radians(heading), speed, yaw_rate]),
        disturbance_Nm=(d_const[0], d_const[1]), disturbance_amplitude_Nm=(d_amp[0], d_amp[1]),
        disturbance_frequency_hz=d_freq, duration_s=duration, step_s=step,
        rms_after_s=rms_after, error_bound_m=bound, sample_count=count, seed=seed,
        resolved=resolved)


def with_tuned_controller(scenario: Scenario, path: str | Path) -> Scenario:
    """The scenario with the controller, nominal model and box of a tuned config.

    The config's hash is checked (:func:`wmr_opt.study.tune.load_tuned`).
    """
    import dataclasses

    from wmr_opt.study.tune import load_tuned

    controller, doc = load_tuned(path)
    nominal = _robot(Table(doc.get("nominal"), "nominal"))
    unc = Table(doc.get("uncertainty"), "uncertainty")
    box = UncertaintyBox(mass=unc.number("mass"), yaw_inertia=unc.number("yaw_inertia"),
                         wheel_radius=unc.number("wheel_radius"),
                         half_track=unc.number("half_track"),
                         d_max_Nm=unc.vector("d_max_Nm", 2))
    unc.finish()
    resolved = dict(scenario.resolved)
    resolved["controller"] = {k: v for k, v in controller.to_dict().items() if k != "d_max_Nm"}
    resolved["nominal"] = {n: getattr(nominal, n) for n in PARAMETER_NAMES}
    resolved["uncertainty"] = {"mass": box.mass, "yaw_inertia": box.yaw_inertia,
                               "wheel_radius": box.wheel_radius, "half_track": box.half_track,
                               "d_max_Nm": list(box.d_max_Nm)}
    return dataclasses.replace(scenario, controller=controller, nominal=nominal,
                               uncertainty=box, resolved=resolved)
