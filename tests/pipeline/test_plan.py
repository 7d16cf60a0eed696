"""Stage plan and its section: the numbers shown are the stage's, the path is in free space."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from wmr_opt.errors import ConfigError
from wmr_opt.pipeline.context import StageContext
from wmr_opt.pipeline.runner import run_pipeline
from wmr_opt.pipeline.spec import load_run_spec
from wmr_opt.pipeline.stages import plan as plan_stage
from wmr_opt.planning.geometry import free_space_of, load_map
from wmr_opt.report.html import format_value
from wmr_opt.report.run_layout import RUN_FILE, read_json
from wmr_opt.report.run_report import write_run_report
from wmr_opt.report.run_sections import plan as plan_section
from wmr_opt.report.run_sections.common import RunView
from wmr_opt.sim.scenario import load_scenario

STUDIES = Path(__file__).resolve().parents[2] / "studies"
SMOKE = STUDIES / "paper_smoke.toml"


@pytest.fixture(scope="module")
def run_out(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """OUT of a smoke run of the plan stage alone."""
    out = tmp_path_factory.mktemp("plan_run")
    outcome = run_pipeline(load_run_spec(SMOKE), out, only=("plan",), show_progress=False)
    assert outcome.stages[0][:2] == ("plan", "ran")
    return out


def _data(out: Path) -> dict:
    return read_json(out / "plan" / "result.json")["data"]


def _section(out: Path) -> dict:
    return plan_section.section(RunView(out, read_json(out / RUN_FILE)))


def test_the_smoke_scale_sets_the_grid_and_the_limit(run_out):
    data = _data(run_out)
    assert data["timing"]["method"] == "optimal"
    assert data["timing"]["grid_points"] == 250  # [run.smoke.plan]
    assert data["timing_table"]["wheel_torque_limit_Nm"] == 20.0
    assert data["timing"]["robust_plants"] == 64  # every vertex of the scenario's box
    assert data["rest_to_rest"]["torque_limit_Nm"] == 20.0


def test_section_numbers_equal_the_stage_data(run_out):
    data, sec = _data(run_out), _section(run_out)
    assert sec["template"] == "run/plan.html" and sec["anchor"] == "plan"
    row = sec["plan_table"]["rows"][0]
    assert row == [data["shortest_length_m"], data["smoothed_length_m"], data["duration_s"],
                   1e3 * data["min_clearance_m"], data["max_curvature_per_m"],
                   data["graph_vertices"], data["graph_edges"], data["plan_s"]]
    rest = data["rest_to_rest"]
    assert sec["rest_table"]["rows"][0][:5] == [
        1e3 * rest["max_error_m"], 1e3 * rest["final_error_m"], rest["peak_wheel_torque_Nm"],
        rest["torque_limit_Nm"], 1e3 * rest["final_speed_mps"]]
    limits = {r[0]: r[1:] for r in sec["limits_table"]["rows"]}
    torque = limits[plan_section.LIMIT_ROWS["wheel_torque_Nm"]]
    assert torque[:2] == [data["limits"]["wheel_torque_Nm"]["peak"], 20.0]
    usable = sec["limits_table"]["rows"][-1]
    assert usable[2] == data["limits"]["wheel_torque_Nm"]["usable"] == 14.0
    assert usable[3] == 100.0 * usable[1] / 14.0
    assert f"{data['shortest_length_m']:.3f} m" in sec["summary"][0]
    assert f"{data['graph_vertices']} vertices / {data['graph_edges']} edges" in sec["summary"][0]
    assert f"{1e3 * rest['max_error_m']:.3g} mm" in sec["summary"][1]
    for rel in sec["figures"].values():
        assert (run_out / rel).is_file() and (run_out / rel).stat().st_size > 10_000


def test_the_page_prints_the_stage_numbers(run_out):
    data = _data(run_out)
    html = write_run_report(run_out).read_text()
    summary = (run_out / "summary.md").read_text()
    for value in (data["shortest_length_m"], data["smoothed_length_m"],
                  1e3 * data["min_clearance_m"], data["max_curvature_per_m"],
                  1e3 * data["rest_to_rest"]["max_error_m"],
                  data["rest_to_rest"]["peak_wheel_torque_Nm"]):
        assert f"<td>{format_value(float(value))}</td>" in html
    assert f"<td>{data['graph_vertices']}</td>" in html
    for rel in _section(run_out)["figures"].values():
        assert f'src="{rel}"' in html
    assert "## The planner" in summary and _section(run_out)["summary"][0] in summary


def test_the_smoothed_path_is_collision_free_per_the_data(run_out):
    data = _data(run_out)
    paths = np.load(run_out / data["paths"])
    pts = np.stack([paths["smoothed_x_m"], paths["smoothed_y_m"]], axis=1)
    planning_map = load_map(data["map"])
    free = free_space_of(planning_map)
    import shapely

    region = free.region
    assert data["collision_free"]
    assert np.all(shapely.covers(region, shapely.points(pts)))
    assert data["min_clearance_m"] >= 0.0
    assert float(np.min(free.distance_to_boundary(pts))) >= data["min_clearance_m"] - 1e-6
    seg = np.hypot(*np.diff(pts, axis=0).T)
    assert math.isclose(seg.sum(), data["smoothed_length_m"], rel_tol=1e-3)
    short = paths["shortest_m"]
    assert math.isclose(np.hypot(*np.diff(short, axis=0).T).sum(), data["shortest_length_m"],
                        rel_tol=1e-9)
    assert np.allclose(pts[0], planning_map.start) and np.allclose(pts[-1], planning_map.goal)
    assert data["shortest_length_m"] <= data["smoothed_length_m"]


def test_the_robot_goes_from_rest_to_rest_within_the_limit(run_out):
    data = _data(run_out)
    rest = data["rest_to_rest"]
    paths = np.load(run_out / data["paths"])
    assert not rest["diverged"]
    assert rest["peak_wheel_torque_Nm"] <= 20.0 * (1 + 1e-12)
    assert rest["final_speed_mps"] < 1e-3 and rest["final_error_m"] < 1e-2
    assert rest["arrived_at_s"] <= rest["reference_duration_s"] + 1.0
    assert math.isclose(rest["reference_duration_s"], data["duration_s"], rel_tol=1e-12)
    assert paths["run_v_mps"][0] == 0.0 and paths["run_ref_v_mps"][0] < 1e-9
    assert np.max(paths["run_error_m"]) <= rest["max_error_m"]
    for name in ("speed_mps", "accel_mps2", "lateral_accel_mps2", "wheel_speed_radps"):
        entry = data["limits"][name]
        assert entry["peak"] <= entry["limit"] * (1 + 1e-3), name
    assert data["limits"]["wheel_torque_Nm"]["peak"] <= 14.0 * (1 + 1e-3)


def test_the_written_scenario_plans_the_same_reference(run_out):
    data = _data(run_out)
    scenario = load_scenario(run_out / data["rest_to_rest"]["scenario"])
    assert scenario.controller.wheel_torque_limit_Nm == 20.0
    assert scenario.resolved["reference"]["timing"]["grid_points"] == 250
    assert math.isclose(scenario.reference.duration_s, data["duration_s"], rel_tol=1e-6)


def _ctx(tmp_path: Path, **override: object) -> StageContext:
    spec = load_run_spec(SMOKE)
    settings = {**spec.stages["plan"], **override}
    folder = tmp_path / "plan"
    folder.mkdir(parents=True, exist_ok=True)
    return StageContext(spec, "plan", settings, tmp_path, folder)


@pytest.mark.parametrize(("key", "value"), [("timing", "fastest"),
                                            ("wheel_torque_limit_Nm", -1.0),
                                            ("grid_points", 2), ("settle_s", -1.0),
                                            ("map", "/nonexistent/map.toml")])
def test_bad_settings_name_their_key(tmp_path, key, value):
    with pytest.raises(ConfigError, match=rf"run\.plan\.{key}"):
        plan_stage.run(_ctx(tmp_path, **{key: value}))


def test_a_spec_with_a_bad_timing_type_names_the_key(tmp_path):
    spec = tmp_path / "bad.toml"
    spec.write_text(f'[run]\nextends = "{SMOKE.as_posix()}"\n\n[run.plan]\ntiming = 3\n')
    with pytest.raises(ConfigError, match=r"run\.plan\.timing: expected a string"):
        load_run_spec(spec)


def test_the_cli_plans_the_same_reference_as_the_stage(run_out):
    """``wmr-opt plan --json`` and the plan stage share one rule (``plan_reference``)."""
    import json

    from click.testing import CliRunner

    from wmr_opt.cli import cli
    from wmr_opt.planning.timing import sample_trajectory

    spec = load_run_spec(SMOKE)
    settings = spec.stages["plan"]
    period = 0.1
    res = CliRunner().invoke(cli, [
        "plan", settings["map"], "--json", "--sample-period-s", str(period),
        "--timing", settings["timing"], "--scenario", str(spec.scenario_file),
        "--grid-points", str(settings["grid_points"]),
        "--wheel-torque-limit-Nm", str(settings["wheel_torque_limit_Nm"])])
    assert res.exit_code == 0, res.output
    doc = json.loads(res.output)
    data = _data(run_out)
    assert doc["duration_s"] == data["duration_s"]
    assert doc["timing"]["method"] == data["timing"]["method"] == "optimal"
    assert doc["timing"]["robust_plants"] == data["timing"]["robust_plants"]
    # the stage's own reference, sampled as the CLI samples
    ctx = StageContext(spec, "plan", settings, run_out, run_out / "plan")
    planning_map = load_map(settings["map"])
    timing = plan_stage._timing(planning_map, settings)
    result, _report, _s = plan_stage.plan_and_time(planning_map, timing,
                                                   *plan_stage._robot_and_box(ctx))
    assert result.trajectory.duration_s == data["duration_s"]
    stage_samples = sample_trajectory(result.trajectory, period)
    for key in ("t_s", "x_m", "y_m", "heading_rad"):
        assert np.array_equal(np.asarray(doc["samples"][key]),
                              np.asarray(stage_samples[key])), key
