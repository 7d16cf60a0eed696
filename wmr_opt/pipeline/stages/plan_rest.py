"""The plan stage's tracking run: the paper's controller from rest to rest on the plan.

The run's scenario file with its ``[reference]`` replaced by a ``plan`` reference of the
stage's map (timed as the stage times it), the robot starting at rest at the map's start
pose, the controller's wheel torques limited and its boundary layer set by the stage, and a
simulated time of the reference's duration plus ``settle_s`` (as ``studies/rest_to_rest.toml``
does for its own map). The scenario is written to ``OUT/plan/rest_to_rest.toml``, so
``wmr-opt simulate`` runs it again.
"""

from __future__ import annotations

import copy
import dataclasses
import logging
import math
from pathlib import Path
from typing import Any

import numpy as np

from wmr_opt.config import Table, dump_toml, load_toml, write_text_atomic
from wmr_opt.errors import ConfigError
from wmr_opt.planning.geometry import PlanningMap
from wmr_opt.planning.timing import PlanTiming
from wmr_opt.sim.references import read_reference
from wmr_opt.sim.scenario import Scenario, scenario_from_dict
from wmr_opt.trajectory import Trajectory

logger = logging.getLogger(__name__)

#: File name of the written scenario inside the stage's folder.
SCENARIO_FILE = "rest_to_rest.toml"


def rest_scenario_table(scenario_file: Path, planning_map: PlanningMap, timing: PlanTiming,
                        start_heading_rad: float, settings: dict[str, Any],
                        duration_s: float) -> dict[str, Any]:
    """The scenario document of the tracking run.

    Parameters
    ----------
    scenario_file : pathlib.Path
        The run's scenario (robot, box, gains, disturbance, simulation step).
    planning_map : PlanningMap
        The stage's map (its start pose is the robot's initial pose).
    timing : PlanTiming
        The timing of the plan (written as ``[reference.timing]``).
    start_heading_rad : float
        Heading of the planned trajectory at its start [rad].
    settings : dict
        The stage's settings (``map``, ``wheel_torque_limit_Nm``, ``boundary_layer``).
    duration_s : float
        Simulated time [s].

    Returns
    -------
    dict
        A scenario document (one sample, no ``[run]`` table).
    """
    raw = copy.deepcopy(load_toml(scenario_file, "scenario file"))
    for table in ("samples", "run", "reference", "measurement", "estimator"):
        raw.pop(table, None)  # one sample of the true plant, in the ideal loop
    raw["reference"] = {"kind": "plan", "map": str(Path(settings["map"]).resolve()),
                        "timing": timing.values()}
    raw["initial"] = {"position_m": list(planning_map.start),
                      "heading_deg": math.degrees(start_heading_rad),
                      "speed_mps": 0.0, "yaw_rate_radps": 0.0}
    raw.setdefault("controller", {})
    raw["controller"]["wheel_torque_limit_Nm"] = float(settings["wheel_torque_limit_Nm"])
    raw["controller"]["boundary_layer"] = list(settings["boundary_layer"])
    raw.setdefault("simulation", {})
    raw["simulation"]["duration_s"] = float(duration_s)
    rms_after = raw["simulation"].get("rms_after_s", 5.0)
    raw["simulation"]["rms_after_s"] = min(float(rms_after), 0.5 * float(duration_s))
    return raw


def build_rest_scenario(raw: dict[str, Any], folder: Path, trajectory: Trajectory
                        ) -> tuple[Scenario, Path]:
    """Write the tracking scenario to ``folder``; the :class:`Scenario` tracking ``trajectory``.

    The file's ``plan`` reference plans and times the same trajectory again when read
    (``wmr-opt simulate``); here the stage's own ``trajectory`` (planned from the same
    map, start pose, timing and plants) is tracked, so the run is not planned twice.

    Parameters
    ----------
    raw : dict
        :func:`rest_scenario_table`.
    folder : pathlib.Path
        The stage's folder.
    trajectory : Trajectory
        The stage's planned and timed reference.

    Returns
    -------
    tuple
        The scenario and the file written.

    Raises
    ------
    ConfigError
        Naming ``run.plan`` and the scenario key that is wrong.
    """
    path = folder / SCENARIO_FILE
    write_text_atomic(path, dump_toml(raw, header="The plan stage's rest-to-rest run "
                                                  "(wmr-opt run); 'wmr-opt simulate' runs it"))
    placeholder = {**raw, "reference": {"kind": "line", "speed_mps": 0.1}}
    try:
        scenario = scenario_from_dict(placeholder, base_dir=folder)
        spec = read_reference(Table(copy.deepcopy(raw["reference"]), "reference"), folder)
    except ConfigError as err:
        raise ConfigError(f"run.plan (the rest-to-rest scenario): {err}") from None
    return dataclasses.replace(scenario, reference_spec=spec, reference=trajectory), path


def rest_metrics(scenario: Scenario) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """Simulate the tracking run: its key numbers and the series its figure draws.

    Parameters
    ----------
    scenario : Scenario
        :func:`build_rest_scenario`.

    Returns
    -------
    tuple
        Metrics (``max_error_m`` and ``final_error_m`` [m] over the whole run,
        ``peak_wheel_torque_Nm`` [N m], ``final_speed_mps`` and ``final_yaw_rate_radps``
        at the end, ``arrived_at_s``, ``duration_s``, ``reference_duration_s`` [s],
        ``diverged``, ``elapsed_s``) and the series (``t_s``, ``x_m``, ``y_m``, ``ref_x_m``,
        ``ref_y_m``, ``ref_v_mps``, ``error_m``, ``v_mps``, ``tau1_Nm``, ``tau2_Nm``).
    """
    result = scenario.run(record=True)
    tr = result.trace
    ch = {k: np.asarray(v[:, 0]) for k, v in tr.channels.items()}
    ref = tr.reference
    series = {"t_s": np.asarray(tr.t_s), "x_m": ch["x_m"], "y_m": ch["y_m"],
              "ref_x_m": ref.x[0], "ref_y_m": ref.y[0],
              "ref_v_mps": np.hypot(ref.x[1], ref.y[1]), "error_m": ch["error_m"],
              "v_mps": ch["v_mps"], "tau1_Nm": ch["tau1_Nm"], "tau2_Nm": ch["tau2_Nm"]}
    m = result.metrics
    metrics = {"max_error_m": float(np.max(ch["error_m"])),
               "final_error_m": float(m["final_error_m"][0]),
               "peak_wheel_torque_Nm": float(m["peak_wheel_torque_Nm"][0]),
               "final_speed_mps": abs(float(ch["v_mps"][-1])),
               "final_yaw_rate_radps": abs(float(ch["w_radps"][-1])),
               "arrived_at_s": float(m["arrived_at_s"][0]),
               "duration_s": scenario.simulation.duration_s,
               "reference_duration_s": float(scenario.reference.duration_s),
               "torque_limit_Nm": scenario.controller.wheel_torque_limit_Nm,
               "diverged": bool(m["diverged"][0]), "elapsed_s": float(result.elapsed_s)}
    return metrics, series
