"""Scenario keys as sweep axes: syntax, up-front validation, resume, analysis and report."""

import json
import tomllib
from pathlib import Path

import pytest

from wmr_opt.errors import ConfigError
from wmr_opt.report.study_report import write_report
from wmr_opt.study.export import rows
from wmr_opt.study.finish import finish
from wmr_opt.study.runner import run_study
from wmr_opt.study.spec import load_spec, spec_from_dict
from wmr_opt.study.store import StudyStore

STUDIES = Path(__file__).resolve().parents[2] / "studies"
EXAMPLE = STUDIES / "examples" / "scenario_axes.toml"


def _spec(sweep, scenario=None, kind="sweep", extra=None):
    data = {"study": {"kind": kind, "scenario": str(STUDIES / "paper.toml")},
            "scenario": {"simulation": {"duration_s": 1.5, "rms_after_s": 1.0},
                         **(scenario or {})},
            "sweep": sweep, "criteria": {"max_error_m": 0.001}, **(extra or {})}
    return spec_from_dict(data)


PERIOD = {"gamma": [3.0, 5.0], "controller.control_period_s": [0.001, 0.004]}


def _done(out):
    with StudyStore(out) as st:
        return {r.id: r for r in st.points() if r.status == "done"}


def test_a_single_axis_multiplies_the_gain_grid_and_reaches_the_simulation(tmp_path):
    spec = _spec(PERIOD)
    axis = spec.params["axes"]["controller.control_period_s"]
    assert axis["unit"] == "s" and axis["labels"] == ["0.001", "0.004"]
    assert [c["conditions"] for c in spec.conditions] == [
        {"controller.control_period_s": "0.001"}, {"controller.control_period_s": "0.004"}]
    out = run_study(spec, tmp_path, workers=0, show_progress=False)
    assert out.complete and out.computed == 4
    done = _done(tmp_path)
    assert len(done) == 4  # distinct ids: the condition is part of each point's id
    err = {(r.params["gamma"][0], r.params["conditions"]["controller.control_period_s"]):
           r.result["summary"]["worst"]["max_error_m"] for r in done.values()}
    for gamma in (3.0, 5.0):  # a slower control loop tracks worse
        assert err[(gamma, "0.004")] > 1.05 * err[(gamma, "0.001")]
    for r in done.values():  # a condition carries the tables it changes, and only those
        period = float(r.params["conditions"]["controller.control_period_s"])
        if period == spec.scenario["controller"]["control_period_s"]:
            assert r.params["scenario"] == {}
        else:
            assert set(r.params["scenario"]) == {"controller"}
            assert r.params["scenario"]["controller"]["control_period_s"] == period


def test_resume_recomputes_nothing_done(tmp_path, monkeypatch):
    spec = _spec(PERIOD)
    ref = run_study(spec, tmp_path / "ref", workers=0, show_progress=False)
    writes = []
    commit = StudyStore.commit_result
    monkeypatch.setattr(StudyStore, "commit_result",
                        lambda self, pid, *a: (writes.append(pid), commit(self, pid, *a)))

    def stop_after_1(count):
        if count == 1:
            raise KeyboardInterrupt

    part = run_study(spec, tmp_path / "cut", workers=0, show_progress=False,
                     on_commit=stop_after_1)
    assert part.interrupted and part.status["done"] == 1
    first = list(writes)
    rest = run_study(spec, tmp_path / "cut", workers=0, show_progress=False)
    assert rest.complete and rest.computed == ref.computed - 1
    assert len(writes) == ref.computed and len(set(writes)) == len(writes)  # each once
    again = run_study(spec, tmp_path / "cut", workers=0, show_progress=False)
    assert again.computed == 0 and again.complete and len(writes) == ref.computed
    assert first == writes[:1]
    assert {i: r.result for i, r in _done(tmp_path / "cut").items()} == \
        {i: r.result for i, r in _done(tmp_path / "ref").items()}


def test_changing_the_axis_values_changes_the_point_ids(tmp_path):
    a = run_study(_spec(PERIOD), tmp_path / "a", workers=0, show_progress=False)
    other = {**PERIOD, "controller.control_period_s": [0.001, 0.002]}
    b = run_study(_spec(other), tmp_path / "b", workers=0, show_progress=False)
    assert a.complete and b.complete
    assert not set(_done(tmp_path / "a")) & set(_done(tmp_path / "b"))


def test_a_combined_axis_equals_the_keys_set_in_the_scenario(tmp_path):
    settings = [{"controller.control_period_s": 0.001},
                {"controller": {"control_period_s": 0.002}, "simulation.step_s": 0.0005}]
    spec = _spec({"gamma": [5.0], "axes": {"loop": {"values": settings,
                                                    "labels": ["1 ms", "2 ms / 0.5 ms"]}}})
    axis = spec.params["axes"]["loop"]
    assert axis["keys"] == ["controller.control_period_s", "simulation.step_s"]
    assert axis["settings"]["2 ms / 0.5 ms"] == {"controller.control_period_s": 0.002,
                                                 "simulation.step_s": 0.0005}
    run_study(spec, tmp_path / "axis", workers=0, show_progress=False)
    by_label = {r.params["conditions"]["loop"]: r.result
                for r in _done(tmp_path / "axis").values()}
    plain = _spec({"gamma": [5.0]}, scenario={
        "controller": {"control_period_s": 0.002},
        "simulation": {"duration_s": 1.5, "rms_after_s": 1.0, "step_s": 0.0005}})
    run_study(plain, tmp_path / "plain", workers=0, show_progress=False)
    (direct,) = [r.result for r in _done(tmp_path / "plain").values()]
    assert by_label["2 ms / 0.5 ms"]["metrics"] == direct["metrics"]
    assert by_label["1 ms"]["metrics"] != direct["metrics"]


def test_a_combined_axis_default_labels_name_its_keys():
    spec = _spec({"axes": {"loop": {"values": [{"controller.control_period_s": 0.001},
                                               {"controller.control_period_s": 0.002}]}}})
    assert spec.params["axes"]["loop"]["labels"] == ["controller.control_period_s=0.001",
                                                     "controller.control_period_s=0.002"]


def test_unquoted_dotted_keys_are_the_same_axis():
    quoted = _spec({"simulation.step_s": [0.001, 0.0005]})
    dotted = _spec({"simulation": {"step_s": [0.001, 0.0005]}})
    assert quoted.params == dotted.params and quoted.hash == dotted.hash


@pytest.mark.parametrize("sweep, message", [
    ({"simulation.step_s": [0.001, 0.0005, "x"]},
     r'sweep\."simulation\.step_s"\[2\]: expected a finite number \[s\] > 0, got \'x\''),
    ({"simulation.step_s": [0.001, 0.003]},
     r'sweep\."simulation\.step_s"\[1\]: expected a step that divides '
     r'controller\.control_period_s'),
    ({"controller.accel_estimate": ["nominal", "guess"]},
     r'sweep\."controller\.accel_estimate"\[1\]: expected one of'),
    ({"camera.rate_hz": [30.0]}, r'sweep\."camera\.rate_hz": unknown scenario table '
                                 r"'camera'"),
    ({"simulation.stepsize": [0.001]}, r'sweep\."simulation\.stepsize"\[0\]: unknown key'),
    ({"controller.rho": [5.0]}, r'sweep\."controller\.rho": controller\.rho is a gain'),
    ({"simulation.step_s": []}, r'sweep\."simulation\.step_s": expected a non-empty list'),
    ({"simulation.step_s": [0.001, 0.001]}, r'sweep\."simulation\.step_s"\[1\]: 0\.001 is '
                                            r"already value \[0\]"),
    ({"axes": {"loop": {"values": [{"simulation.step_s": -1.0}]}}},
     r'sweep\.axes\.loop\.values\[0\]\."simulation\.step_s": expected a finite number \[s\] '
     r"> 0, got -1\.0"),
    ({"axes": {"loop": {"values": [{"nope.key": 1}]}}},
     r'sweep\.axes\.loop\.values\[0\]\."nope\.key": unknown scenario table'),
    ({"axes": {"loop": {"values": [{"simulation.step_s": 0.001}], "labels": ["a", "b"]}}},
     r"sweep\.axes\.loop\.labels: expected 1 distinct strings"),
    ({"axes": {"loop": {"value": []}}}, r"sweep\.axes\.loop\.value: unknown key"),
    ({"simulation.step_s": [0.001], "axes": {"loop": {"values": [
        {"simulation.step_s": 0.0005}]}}}, r"simulation\.step_s is moved by two axes"),
])
def test_bad_axes_name_the_sweep_key(sweep, message):
    with pytest.raises(ConfigError, match=message):
        _spec(sweep)


def test_a_combination_that_no_single_value_breaks_is_refused():
    # each value is fine alone with the scenario's 2 ms loop; 3 ms with 2 ms steps is not
    with pytest.raises(ConfigError, match=r"sweep: conditions controller\.control_period_s "
                                          r"= 0\.003, simulation\.step_s = 0\.002: expected "
                                          r"a step that divides"):
        _spec({"controller.control_period_s": [0.002, 0.003],
               "simulation.step_s": [0.001, 0.002]},
              scenario={"controller": {"control_period_s": 0.002}})


def test_tune_refuses_scenario_axes():
    with pytest.raises(ConfigError, match=r'sweep\."simulation\.step_s": a tune study takes '
                                          r"no scenario axis"):
        _spec({"gamma": [5.0], "simulation.step_s": [0.001]}, kind="tune",
              extra={"tune": {"refine_evaluations": 0}})


def test_a_reference_key_rebuilds_the_trajectory(tmp_path):
    spec = _spec({"gamma": [5.0], "reference.speed_mps": [0.1, 0.3]})
    assert spec.scenario["reference"]["speed_mps"] == 0.1
    assert [c["scenario"].get("reference", {}).get("speed_mps") for c in spec.conditions] \
        == [None, 0.3]
    run_study(spec, tmp_path, workers=0, show_progress=False)
    err = {r.params["conditions"]["reference.speed_mps"]:
           r.result["summary"]["worst"]["max_error_m"] for r in _done(tmp_path).values()}
    assert err["0.1"] != err["0.3"]


def test_analysis_and_report_over_two_axes(tmp_path):
    spec = _spec({"gamma": [3.0, 5.0], "controller.control_period_s": [0.001, 0.004],
                  "reference.speed_mps": [0.1, 0.2]})
    run_study(spec, tmp_path, workers=0, show_progress=False)
    with StudyStore(tmp_path) as st:
        a = finish(tmp_path, st)
        page = write_report(tmp_path, a, st).read_text()
    sw = a["sweep"]
    assert sw["total"] == 8 and list(sw["axes"]) == ["controller.control_period_s",
                                                     "reference.speed_mps"]
    table = sw["conditions"]["table"]
    assert len(table) == 4 and all(e["points"] == 2 for e in table)
    for e in table:  # the counts are those of the rows
        rows = [r for r in sw["points"] if r["conditions"] == e["conditions"]]
        assert e["criteria"]["max_error_m"] == sum(r["worst"]["max_error_m"] <= 0.001
                                                   for r in rows)
        assert e["passed"] == sum(r["passed"] for r in rows)
        assert sw["points"][e["best"]]["conditions"] == e["conditions"]
        assert sum(r["pareto"] for r in rows) >= 1  # a front within each condition
    robust = sw["conditions"]["robust"]
    for g in robust:
        assert all(r["passed"] for r in sw["points"] if r["gains"] == g)
    assert "Scenario conditions" in page and "max_error_m &lt;= 0.001 at every vertex" in page
    heat = tmp_path / "report" / "conditions_controller_control_period_s_reference_speed_mps.png"
    assert heat.is_file() and heat.name in page
    assert "controller.control_period_s [s]" in page  # the axis's unit in the table


def test_one_axis_report_draws_gain_points_per_setting(tmp_path):
    run_study(_spec(PERIOD), tmp_path, workers=0, show_progress=False)
    with StudyStore(tmp_path) as st:
        page = write_report(tmp_path, finish(tmp_path, st), st).read_text()
    assert (tmp_path / "report" / "conditions_controller_control_period_s_gains.png").is_file()
    assert "conditions_controller_control_period_s_gains.png" in page


def test_the_shipped_example_resolves_its_axes():
    written = tomllib.loads(EXAMPLE.read_text())
    spec = load_spec(EXAMPLE)
    assert spec.kind == "sweep"
    quoted = [k for k in written["sweep"] if "." in k]
    assert quoted and all(k in spec.params["axes"] for k in quoted)
    assert set(written["sweep"]["axes"]) <= set(spec.params["axes"])
    n_gains = len(spec.params["gamma"]) * len(spec.params["rho"]) * len(spec.params["eta"])
    n_conditions = 1
    for axis in spec.params["axes"].values():
        n_conditions *= len(axis["labels"])
    assert len(spec.conditions) == n_conditions and n_gains * n_conditions <= 64


def test_results_and_export_carry_the_conditions(tmp_path):
    run_study(_spec(PERIOD), tmp_path, workers=0, show_progress=False)
    for r in _done(tmp_path).values():
        assert r.result["conditions"] == r.params["conditions"]
    with StudyStore(tmp_path) as st:
        exported = rows(st)
    assert len(exported) == 4 * 64  # a row per (point, vertex)
    params = [json.loads(r["params"]) for r in exported]
    assert all("scenario" not in p for p in params)
    assert {p["conditions"]["controller.control_period_s"] for p in params} == {"0.001",
                                                                               "0.004"}


def test_a_gain_only_sweep_is_as_before(tmp_path):
    spec = _spec({"gamma": [5.0]})
    assert "axes" not in spec.params and spec.conditions == []
    run_study(spec, tmp_path, workers=0, show_progress=False)
    (rec,) = _done(tmp_path).values()
    assert set(rec.params) == {"gamma", "rho", "eta", "boundary_layer",
                               "wheel_torque_limit_Nm"}
    assert "conditions" not in rec.result
    with StudyStore(tmp_path) as st:
        a = finish(tmp_path, st)
        page = write_report(tmp_path, a, st).read_text()
    assert "axes" not in a["sweep"] and "conditions" not in a["sweep"]
    assert "Scenario conditions" not in page and "1 of 1 gain points pass" in page


ESTIMATORS = {"values": [{"estimator.kind": "differentiate"}, {"estimator.kind": "ekf"},
                         {"estimator": {"kind": "ekf", "predict": True}}],
              "labels": ["differentiate", "ekf", "ekf + predict"]}


def test_camera_latency_and_a_combined_estimator_axis(tmp_path):
    """The issue's study: a 25 Hz camera, latency x {differentiate, ekf, ekf + predict}."""
    spec = _spec({"gamma": [5.0], "boundary_layer": [[0.1, 0.3]],
                  "measurement.latency_s": [0.0, 0.04], "axes": {"estimator": ESTIMATORS}},
                 scenario={"simulation": {"duration_s": 3.0, "rms_after_s": 2.0},
                           "measurement": {"camera_rate_hz": 25.0}})
    assert len(spec.conditions) == 6  # 2 latencies x 3 settings, not x 2 x 2
    out = run_study(spec, tmp_path, workers=0, show_progress=False)
    assert out.complete and out.computed == 6
    err = {(r.params["conditions"]["measurement.latency_s"],
            r.params["conditions"]["estimator"]): r.result["summary"]["worst"]["max_error_m"]
           for r in _done(tmp_path).values()}
    for est in ESTIMATORS["labels"]:  # latency costs accuracy whatever the estimator
        assert err[("0.04", est)] > err[("0.0", est)]
    assert err[("0.0", "ekf")] < err[("0.0", "differentiate")]
    assert err[("0.04", "ekf + predict")] < err[("0.04", "ekf")]  # prediction recovers
    assert err[("0.0", "ekf + predict")] == err[("0.0", "ekf")]  # nothing to predict over


def test_a_bad_measurement_value_names_the_sweep_key():
    with pytest.raises(ConfigError, match=r'sweep\."measurement\.latency_s"\[2\]: expected a '
                                          r"finite number \[s\] >= 0, got 'x'"):
        _spec({"measurement.latency_s": [0.0, 0.02, "x"]})
    with pytest.raises(ConfigError, match=r'sweep\.axes\.estimator\.values\[1\]\."estimator'
                                          r'\.kind": expected one of'):
        _spec({"axes": {"estimator": {"values": [{"estimator.kind": "ekf"},
                                                 {"estimator.kind": "kalman"}]}}})


def test_a_setting_acts_as_if_written_in_the_scenario():
    # [nominal] defaults to [robot] where the scenario does not set it: it moves too
    spec = _spec({"robot.mass_kg": [20.6, 25.0]})
    assert spec.conditions[0]["scenario"] == {}
    moved = spec.conditions[1]["scenario"]
    assert set(moved) == {"robot", "nominal"}
    assert moved["robot"]["mass_kg"] == moved["nominal"]["mass_kg"] == 25.0
    kept = _spec({"robot.mass_kg": [25.0]}, scenario={"nominal": {"mass_kg": 20.6}})
    assert set(kept.conditions[0]["scenario"]) == {"robot"}
