"""The nominal run, in the ideal loop and in the camera loop.

The scenario's controller, gains, disturbance and initial state; the camera loop merges
the stage's ``camera`` tables over the scenario's.

Each run writes the paper's Figs. 11-19 and the path, ``metrics.json`` and its trace
(``trace.npz``: time [s], every channel of the first sample, the reference pose), which
the localisation stage renders frames from.
"""

from __future__ import annotations

import json
import logging
from pathlib import Path
from typing import Any

import numpy as np

from wmr_opt.config import json_ready, merge_tables, write_text_atomic
from wmr_opt.errors import ConfigError
from wmr_opt.pipeline.context import StageContext
from wmr_opt.report.sim_figures import plot_run
from wmr_opt.sim.metrics import METRIC_NAMES
from wmr_opt.sim.scenario import Scenario, scenario_from_dict

logger = logging.getLogger(__name__)

#: The two loops of the stage: folder name -> title.
LOOPS = {"ideal": "ideal loop", "camera": "camera loop"}


def scenarios(ctx: StageContext) -> dict[str, Scenario]:
    """The ideal-loop scenario (as written) and the camera-loop one (``camera`` merged).

    Parameters
    ----------
    ctx : StageContext
        The stage.

    Returns
    -------
    dict
        ``{"ideal": Scenario, "camera": Scenario}``, one sample each.
    """
    path = ctx.spec.scenario_file
    raw = ctx.spec.scenario_tables(drop=("samples",))  # one sample: the plant as written
    camera = ctx.settings["camera"]
    bad = [k for k in camera if k not in ("measurement", "estimator")]
    if bad:
        raise ConfigError(f"run.simulate.camera.{bad[0]}: expected only the tables "
                          f"measurement and estimator")
    out = {"ideal": scenario_from_dict(raw, base_dir=path.parent)}
    try:
        out["camera"] = scenario_from_dict(merge_tables(raw, camera), base_dir=path.parent)
    except ConfigError as err:
        raise ConfigError(f"run.simulate.camera: {err}") from None
    if out["camera"].measurement_record()["model"] != "camera":
        raise ConfigError("run.simulate.camera.measurement.camera_rate_hz: expected a camera "
                          "rate > 0 Hz for the camera loop")
    return out


def _save_trace(result: Any, folder: Path) -> Path:
    """The first sample's trace as ``trace.npz`` (time, channels, reference pose)."""
    tr = result.trace
    arrays = {f"ch_{k}": v[:, 0] for k, v in tr.channels.items()}
    ref = tr.reference
    path = folder / "trace.npz"
    np.savez_compressed(path, t_s=tr.t_s, ref_x_m=ref.x[0], ref_y_m=ref.y[0],
                        ref_phi_rad=ref.phi[0], **arrays)
    return path


def run(ctx: StageContext) -> dict[str, Any]:
    """Simulate both loops, draw their figures, save metrics and traces.

    Parameters
    ----------
    ctx : StageContext
        The stage.

    Returns
    -------
    dict
        Per loop (``ideal``, ``camera``): ``metrics`` (every metric of the run), ``loop``
        (the measurement record), ``figures`` (name -> path relative to OUT), ``trace``.
    """
    data: dict[str, Any] = {}
    for loop, scenario in scenarios(ctx).items():
        folder = ctx.folder / loop
        folder.mkdir(parents=True, exist_ok=True)
        result = scenario.run(record=True)
        metrics = {name: float(result.metrics[name][0]) for name in METRIC_NAMES}
        files = plot_run(result.trace, scenario.robot, folder)
        trace = _save_trace(result, folder)
        entry = {"title": LOOPS[loop], "metrics": metrics, "loop": scenario.measurement_record(),
                 "figures": {Path(f).stem: ctx.rel(f) for f in files},
                 "trace": ctx.rel(trace), "elapsed_s": result.elapsed_s,
                 "scenario": scenario.resolved}
        write_text_atomic(folder / "metrics.json", json.dumps(json_ready(entry), indent=1))
        ctx.say(f"{LOOPS[loop]}: max error after {scenario.simulation.rms_after_s:g} s "
                f"{1e3 * metrics['max_error_m']:.3f} mm, peak torque "
                f"{metrics['peak_wheel_torque_Nm']:.2f} N m")
        data[loop] = entry
    data["speed_after_settling_mps"] = _speed_stats(data["ideal"], ctx)
    data["printed_law"] = _printed_law(ctx)
    return data


def _speed_stats(entry: dict[str, Any], ctx: StageContext) -> dict[str, float]:
    """Mean, smallest and largest forward speed [m/s] after ``rms_after_s`` (ideal loop)."""
    with np.load(ctx.input_file(entry["trace"])) as tr:
        after = entry["scenario"]["simulation"]["rms_after_s"]
        keep = tr["t_s"] >= after
        v = tr["ch_v_mps"][keep]
    return {"after_s": float(after), "mean": float(np.mean(v)), "min": float(np.min(v)),
            "max": float(np.max(v))}


def _printed_law(ctx: StageContext) -> dict[str, Any]:
    """The paper's printed law (the minus sign of its Eq. 18) on the same scenario."""
    raw = ctx.spec.scenario_tables(drop=("samples",))
    raw.setdefault("controller", {})["heading_switch"] = "paper"
    scenario = scenario_from_dict(raw, base_dir=ctx.spec.scenario_file.parent)
    result = scenario.run()
    m = {name: float(result.metrics[name][0]) for name in METRIC_NAMES}
    ctx.say(f"printed law (heading_switch = \"paper\"): diverged = {bool(m['diverged'])}"
            + (f" at {m['diverged_at_s']:.2f} s" if m["diverged"] else ""))
    return {"diverged": bool(m["diverged"]), "diverged_at_s": m["diverged_at_s"],
            "max_error_m": m["max_error_m"],
            "error_bound_m": scenario.simulation.error_bound_m}
