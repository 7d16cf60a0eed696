"""Scenarios: the TOML description of a simulation, read strictly into plain values.

A scenario has the tables ``[robot]``, ``[nominal]``, ``[uncertainty]``, ``[controller]``,
``[reference]``, ``[initial]``, ``[disturbance]``, ``[simulation]`` and ``[samples]``; all
keys are optional and unknown keys are errors (see the README and ``studies/paper.toml``).
Each table is declared once, as a dataclass of :func:`wmr_opt.config.key` fields, in the
module that owns it (:data:`TABLES`); reading, checking, the resolved dump and the README's
key table (:func:`key_table_markdown`) all come from those declarations.
"""

from __future__ import annotations

import dataclasses
import functools
import logging
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from wmr_opt.config import Table, load_toml, read_table, table_values
from wmr_opt.control.estimator import EstimatorConfig
from wmr_opt.control.smc import SMCConfig
from wmr_opt.control.tuned import (
    describe_differences,
    load_tuned,
    loop_differences,
    table_differences,
)
from wmr_opt.errors import ConfigError, SimulationError
from wmr_opt.model.params import PlantBatch, RobotParams, UncertaintyBox
from wmr_opt.planning.topp import TimingLimits
from wmr_opt.sim.batch import (
    BatchInputs,
    BatchResult,
    RunSettings,
    check_work_size,
    simulate_batch,
    substeps,
)
from wmr_opt.sim.camera import CameraLoop
from wmr_opt.sim.measurement import FROM_CALIBRATION, MeasurementModel, NoiseGrid, noise_grid
from wmr_opt.sim.references import (
    REFERENCE_KINDS,
    AnyReference,
    PlanReference,
    PlanTiming,
    read_reference,
    reference_values,
)
from wmr_opt.sim.settings import Disturbance, InitialState, Samples, SimulationSettings
from wmr_opt.trajectory import Trajectory

logger = logging.getLogger(__name__)

#: The scenario's tables in file order, with their declarations (``[reference]`` has one
#: declaration per kind: :data:`wmr_opt.sim.references.REFERENCE_KINDS`).
TABLES: dict[str, type] = {
    "robot": RobotParams, "nominal": RobotParams, "uncertainty": UncertaintyBox,
    "controller": SMCConfig, "initial": InitialState, "disturbance": Disturbance,
    "simulation": SimulationSettings, "samples": Samples, "measurement": MeasurementModel,
    "estimator": EstimatorConfig,
}

#: Margin of the camera's noise map around the reference's bounding box [m].
_NOISE_MAP_MARGIN_M = 0.5


@functools.cache
def _noise_grid(model: MeasurementModel, bounds_m: tuple[float, float, float, float]
                ) -> NoiseGrid:
    return noise_grid(model, bounds_m)


def reference_bounds_m(trajectory: Trajectory, margin_m: float = _NOISE_MAP_MARGIN_M
                       ) -> tuple[float, float, float, float]:
    """``(x0, y0, x1, y1)`` [m]: the reference's bounding box grown by ``margin_m``."""
    ref = trajectory.evaluate(np.linspace(0.0, trajectory.duration_s, 400))
    x, y = ref.x[0], ref.y[0]
    return (round(float(x.min()) - margin_m, 3), round(float(y.min()) - margin_m, 3),
            round(float(x.max()) + margin_m, 3), round(float(y.max()) + margin_m, 3))


@dataclass(frozen=True)
class Scenario:
    """A fully resolved scenario (SI units inside the objects' methods).

    Attributes
    ----------
    robot : RobotParams
        The true plant (the first sample).
    nominal : RobotParams
        The controller's model.
    uncertainty : UncertaintyBox
        Bounds the controller is designed for, and the box samples are drawn from.
    controller : SMCConfig
        Gains and options (``d_max_Nm`` from the box).
    reference_spec : dataclass
        The ``[reference]`` table (one of :data:`~wmr_opt.sim.references.REFERENCE_KINDS`).
    reference : Trajectory
        The reference trajectory built from it.
    initial : InitialState
        ``[initial]``.
    disturbance : Disturbance
        ``[disturbance]``.
    simulation : SimulationSettings
        ``[simulation]``.
    samples : Samples
        ``[samples]``.
    measurement : MeasurementModel
        ``[measurement]``: camera, latency, noise, encoders (default: the ideal loop).
    estimator : EstimatorConfig
        ``[estimator]``: the state the law sees in the camera loop.
    """

    robot: RobotParams
    nominal: RobotParams
    uncertainty: UncertaintyBox
    controller: SMCConfig
    reference_spec: AnyReference
    reference: Trajectory
    initial: InitialState
    disturbance: Disturbance
    simulation: SimulationSettings
    samples: Samples
    measurement: MeasurementModel = MeasurementModel()
    estimator: EstimatorConfig = EstimatorConfig()

    @property
    def resolved(self) -> dict[str, Any]:
        """The scenario with every default filled in, as written next to outputs."""
        return {"robot": table_values(self.robot), "nominal": table_values(self.nominal),
                "uncertainty": table_values(self.uncertainty),
                "controller": table_values(self.controller),
                "reference": reference_values(self.reference_spec),
                "initial": table_values(self.initial),
                "disturbance": table_values(self.disturbance),
                "simulation": table_values(self.simulation),
                "samples": table_values(self.samples),
                "measurement": table_values(self.measurement),
                "estimator": table_values(self.estimator)}

    @property
    def initial_state(self) -> np.ndarray:
        """``[x_m, y_m, phi_rad, v_mps, w_radps]`` at t = 0."""
        return self.initial.state()

    @property
    def sample_count(self) -> int:
        """Number of samples of :meth:`run`."""
        return self.samples.count

    def settings(self, disturbance_frequency_hz: float | None = None) -> RunSettings:
        """The batch run settings (optionally with another sinusoid frequency [Hz])."""
        sim = self.simulation
        freq = (self.disturbance.frequency_hz if disturbance_frequency_hz is None
                else disturbance_frequency_hz)
        return RunSettings(duration_s=sim.duration_s, step_s=sim.step_s,
                           control_period_s=self.controller.control_period_s,
                           rms_after_s=sim.rms_after_s, error_bound_m=sim.error_bound_m,
                           accel_estimate=self.controller.accel_estimate,
                           disturbance_frequency_hz=freq, camera=self.camera_loop())

    def measurement_record(self) -> dict[str, Any]:
        """The loop a run is in, as verification records hold it (JSON/TOML-ready)."""
        loop = self.camera_loop()
        if loop is None:
            return {"model": "ideal",
                    "note": "the law sees the true state every control period"}
        return {"model": "camera", **loop.description(),
                "tables": {"measurement": table_values(self.measurement),
                           "estimator": table_values(self.estimator)}}

    def camera_loop(self) -> CameraLoop | None:
        """The camera loop of the run, or None for the ideal loop."""
        if not self.measurement.camera:
            return None
        grid = _noise_grid(self.measurement, reference_bounds_m(self.reference))
        return CameraLoop(self.measurement, self.estimator, grid,
                          self.nominal.wheel_radius_m, self.nominal.half_track_m)

    def plants(self) -> PlantBatch:
        """The plants of the samples: the first is the scenario's robot and disturbance."""
        first = PlantBatch.single(self.robot, self.disturbance.constant_Nm)
        if self.samples.count == 1:
            return first
        rng = np.random.default_rng(self.samples.seed)
        rest = self.uncertainty.sample(self.samples.count - 1, rng, self.nominal)
        return first.concat(rest)

    def controller_parameters(self, controller: SMCConfig | None = None) -> np.ndarray:
        """The controller's parameter vector (the same for every sample)."""
        return (controller or self.controller).parameter_vector(self.nominal,
                                                                 self.uncertainty)

    def run(self, *, record: bool | None = None, backend: str = "auto") -> BatchResult:
        """Simulate the scenario (recording time histories for a single sample by default)."""
        if record is None:
            record = self.samples.count == 1
        settings = self.settings()
        check_work_size(int(round(settings.duration_s / settings.control_period_s)),
                        substeps(settings.control_period_s, settings.step_s),
                        self.samples.count, record)  # before drawing the samples
        inputs = BatchInputs(self.plants(), self.controller_parameters(), self.initial_state,
                             np.array(self.disturbance.amplitude_Nm))
        return simulate_batch(self.reference, inputs, settings, record=record,
                              backend=backend)


def load_scenario(path: str | Path) -> Scenario:
    """Read and validate a scenario file.

    Raises
    ------
    ConfigError
        Naming the key and what was expected, for any unknown key or bad value.
    """
    path = Path(path)
    return scenario_from_dict(load_toml(path, "scenario file"), base_dir=path.parent)


def _check_timing(controller: SMCConfig, sim: SimulationSettings) -> None:
    try:
        substeps(controller.control_period_s, sim.step_s)
    except SimulationError:
        raise ConfigError(f"simulation.step_s: expected a step that divides "
                          f"controller.control_period_s = {controller.control_period_s} s, "
                          f"got {sim.step_s}") from None
    if sim.duration_s < controller.control_period_s:
        raise ConfigError(f"simulation.duration_s: expected at least one control period "
                          f"({controller.control_period_s} s), got {sim.duration_s}")
    if sim.rms_after_s >= sim.duration_s:
        logger.warning("simulation.rms_after_s = %g s is not before simulation.duration_s = "
                       "%g s: the RMS and maximum error are taken over no time (inf)",
                       sim.rms_after_s, sim.duration_s)


def _reference(spec: AnyReference, sim: SimulationSettings, initial: InitialState,
               nominal: RobotParams, box: UncertaintyBox) -> Trajectory:
    """The reference trajectory: from the robot's initial pose; a plan timed for its plants."""
    pose = tuple(initial.state()[:3])
    if isinstance(spec, PlanReference):
        return spec.trajectory(sim.duration_s, start_pose=pose, nominal=nominal, box=box)
    return spec.trajectory(sim.duration_s, start_pose=pose)


def scenario_from_dict(data: dict[str, Any], base_dir: Path | None = None) -> Scenario:
    """Build a :class:`Scenario` from a parsed TOML document (see :func:`load_scenario`)."""
    base_dir = base_dir or Path.cwd()
    root = Table(data, "")
    robot = read_table(RobotParams, root.table("robot"))
    nominal = read_table(RobotParams, root.table("nominal"), base=robot)  # defaults: [robot]
    box = read_table(UncertaintyBox, root.table("uncertainty"))
    controller = dataclasses.replace(read_table(SMCConfig, root.table("controller")),
                                     d_max_Nm=box.d_max_Nm)
    sim = read_table(SimulationSettings, root.table("simulation"))
    _check_timing(controller, sim)
    ref_spec = read_reference(root.table("reference"), base_dir)
    initial = read_table(InitialState, root.table("initial"))
    disturbance = read_table(Disturbance, root.table("disturbance"))
    samples = read_table(Samples, root.table("samples"))
    measurement = _read_measurement(root.table("measurement"), base_dir, controller)
    estimator = read_table(EstimatorConfig, root.table("estimator"))
    root.raw("run", None)  # the pipeline's settings (``wmr-opt run``), not the scenario's
    root.finish()
    return Scenario(robot=robot, nominal=nominal, uncertainty=box, controller=controller,
                    reference_spec=ref_spec,
                    reference=_reference(ref_spec, sim, initial, nominal, box),
                    initial=initial, disturbance=disturbance, simulation=sim,
                    samples=samples, measurement=measurement, estimator=estimator)


def _read_measurement(table: Table, base_dir: Path, controller: SMCConfig
                      ) -> MeasurementModel:
    """``[measurement]``, with the calibration path made absolute and the rate checked."""
    model = read_table(MeasurementModel, table)
    if model.calibration and not Path(model.calibration).is_absolute():
        model = dataclasses.replace(model, calibration=str(base_dir / model.calibration))
    if model.position_noise_mm == FROM_CALIBRATION and not Path(model.calibration).is_file():
        raise ConfigError(f"measurement.calibration: expected a calibration file, "
                          f"{model.calibration} does not exist")
    period = controller.control_period_s
    if model.camera and model.camera_rate_hz * period > 1.0 + 1e-9:
        raise ConfigError(f"measurement.camera_rate_hz: expected at most one frame per "
                          f"control period (<= {1.0 / period:g} Hz for "
                          f"controller.control_period_s = {period:g} s), got "
                          f"{model.camera_rate_hz:g}")
    return model


def with_tuned_controller(scenario: Scenario, path: str | Path, *,
                          allow_unverified: bool = False,
                          allow_other_box: bool = False,
                          loop: str = "scenario") -> Scenario:
    """The scenario with the controller, nominal model and box of a tuned config.

    The config's hash and verification are checked
    (:func:`wmr_opt.control.tuned.load_tuned`), and it is refused where the scenario's
    uncertainty box, or the loop of the run, differs from the one it was verified in,
    unless ``allow_other_box`` (``--other-loop``, alias ``--other-box``). A refusal names
    the keys that differ, both values, and what would make them agree.

    Parameters
    ----------
    scenario : Scenario
        The scenario whose controller, nominal model and box are replaced.
    path : path
        The tuned config (``tuned.toml``).
    allow_unverified : bool
        Accept a config whose verification did not pass (``--unverified``).
    allow_other_box : bool
        Accept a config verified in another loop or under another box.
    loop : str
        ``"scenario"``: the run is in the scenario's loop (its ``[measurement]`` and
        ``[estimator]``); ``"encoders"``: in HIL's loop, the law sees the pose the board's
        encoders give (no camera), whatever the scenario's tables say.
    """
    tuned = load_tuned(path, allow_unverified=allow_unverified)
    box = table_values(scenario.uncertainty)
    verified_box = tuned.verified_under.get("uncertainty", table_values(tuned.uncertainty))
    if box != verified_box and not allow_other_box:
        diffs = describe_differences(table_differences(verified_box, box, "uncertainty"))
        raise ConfigError(f"{path}: verified under another uncertainty box than the "
                          f"scenario's: {diffs}; write the verified values into the "
                          f"scenario's [uncertainty], or pass --other-box to use it anyway")
    verified_loop = tuned.verified_under.get("measurement")
    if loop == "encoders":
        run_model, run_tables, run_name = "ideal", None, "deploy hil's encoder loop"
    else:
        record = scenario.measurement_record()
        run_model, run_name = record["model"], "the scenario"
        run_tables = {"measurement": table_values(scenario.measurement),
                      "estimator": table_values(scenario.estimator)}
    if verified_loop is not None and (verified_loop.get("model") != run_model or (
            run_model == "camera" and verified_loop.get("tables") != run_tables)):
        if not allow_other_box:
            diffs = describe_differences(loop_differences(verified_loop, run_tables),
                                         run_name)
            if loop == "encoders":
                todo = ("HIL has no camera: pass --other-loop (old name --other-box) to run "
                        "it in the encoder loop anyway")
            else:
                todo = ("give the scenario the verified [measurement] and [estimator] "
                        "values (in the tuned config under "
                        "[verification.verified_under.measurement.tables]; a run spec's "
                        "[run.simulate.camera.*] tables), or pass --other-loop (old name "
                        "--other-box) to run it in the scenario's loop anyway")
            where = ("deploy hil runs the ideal loop with encoder feedback" if loop == "encoders"
                     else f"the scenario runs the {run_model} loop")
            raise ConfigError(f"{path}: verified in the {verified_loop.get('model')} loop, "
                              f"but {where}: {diffs}; {todo}")
        logger.warning("%s was verified in another loop than the run's", path)
    return dataclasses.replace(scenario, controller=tuned.controller, nominal=tuned.nominal,
                               uncertainty=tuned.uncertainty)


def key_table_markdown() -> str:
    """The README's table of scenario keys, generated from the declarations."""
    from wmr_opt.config import key_rows

    lines = ["| key | default | unit / choices | meaning |", "| --- | --- | --- | --- |"]
    rows = []
    for name, cls in TABLES.items():
        if name == "nominal":
            rows.append(("nominal.*", "= [robot]", "", "the controller's model: the keys of "
                         "[robot], each defaulting to the [robot] value"))
            continue
        rows.extend(key_rows(cls, name))
        if name == "controller":
            rows.append(("reference.kind", '"circle"',
                         " \\| ".join(f'"{k}"' for k in REFERENCE_KINDS),
                         "the reference; its other keys depend on the kind"))
            for kind, ref_cls in REFERENCE_KINDS.items():
                rows.extend((f"{k} ({kind})", d, u, h) for k, d, u, h in
                            key_rows(ref_cls, "reference"))
            for timing_cls in (PlanTiming, TimingLimits):
                rows.extend((f"{k} (plan)", d, u, h) for k, d, u, h in
                            key_rows(timing_cls, "reference.timing"))
    for k, d, u, h in rows:
        lines.append(f"| `{k}` | {d} | {u} | {h.replace('|', chr(92) + '|')} |")
    return "\n".join(lines) + "\n"
