import json
from pathlib import Path

import pytest
from scipy.stats import binom

from wmr_opt.errors import ConfigError, StudyError
from wmr_opt.study.montecarlo import analyse as mc_analyse
from wmr_opt.study.montecarlo import clopper_pearson_upper
from wmr_opt.study.spec import load_spec, spec_from_dict
from wmr_opt.study.store import StudyStore
from wmr_opt.study.sweep import pareto_front

STUDIES = Path(__file__).resolve().parents[2] / "studies"


SCENARIO_FILES = {"paper", "plan_tracking"}  # scenarios for `wmr-opt simulate`, not specs


@pytest.mark.parametrize("name", sorted(p.stem for p in STUDIES.glob("*.toml")
                                        if p.stem not in SCENARIO_FILES))
def test_shipped_specs_load(name):
    spec = load_spec(STUDIES / f"{name}.toml")
    assert spec.kind in name.replace("gain_sweep", "sweep").replace("monte_carlo", "montecarlo")\
        .replace("worst_case", "worstcase")
    assert spec.resolved["scenario"]["robot"]["mass_kg"] == 20.6
    assert len(spec.hash) == 64


def _base(**over):
    d = {"study": {"kind": "sweep", "scenario": str(STUDIES / "paper.toml")},
         "sweep": {"gamma": [5.0]}}
    for k, v in over.items():
        d[k] = v
    return d


@pytest.mark.parametrize("data, key", [
    (_base(sweep={"gama": [5.0]}), "sweep.gama"),
    (_base(sweep={"gamma": [-1.0]}), "sweep.gamma"),
    (_base(criteria={"max_eror_m": 1.0}), "criteria.max_eror_m"),
    ({"study": {"kind": "sweeps"}}, "study.kind"),
    (_base(scenario={"robot": {"mass_kg": -3.0}}), "robot.mass_kg"),
    (_base(extra={"a": 1}), "extra"),
])
def test_bad_specs_name_the_key(data, key):
    with pytest.raises(ConfigError, match=key.replace(".", r"\.")):
        spec_from_dict(data)


def test_scenario_overrides_and_hash_changes():
    a = spec_from_dict(_base())
    b = spec_from_dict(_base(scenario={"simulation": {"duration_s": 3.0}}))
    assert b.scenario["simulation"]["duration_s"] == 3.0
    assert a.hash != b.hash and a.hash == spec_from_dict(_base()).hash


def test_store_refuses_another_spec_unless_fresh(tmp_path):
    with StudyStore(tmp_path, "a" * 64, {"study": {"name": "one"}}, "v1") as st:
        st.register("grid", [("p1", {"x": 1}), ("p2", {"x": 2})])
        st.commit_result("p1", {"metrics": {}}, 0.1)
        st.commit_failure("p2", "ValueError: boom")
        assert st.status() == {"total": 2, "done": 1, "failed": 1, "pending": 0}
        assert st.todo(["p1", "p2"]) == ["p2"]  # failed points are retried
    with pytest.raises(StudyError, match="another spec.*--fresh"):
        StudyStore(tmp_path, "b" * 64, {}, "v1")
    with StudyStore(tmp_path, "b" * 64, {}, "v1", fresh=True) as st:
        assert st.status()["total"] == 0
    with pytest.raises(StudyError, match="no study store"):
        StudyStore(tmp_path / "nowhere")


def test_clopper_pearson_bound():
    assert clopper_pearson_upper(0, 100) == pytest.approx(1 - 0.05 ** (1 / 100), rel=1e-9)
    for k, n in ((1, 10), (3, 200), (50, 1000)):
        p = clopper_pearson_upper(k, n)
        assert binom.cdf(k, n, p) == pytest.approx(0.05, abs=1e-9)
    assert clopper_pearson_upper(5, 5) == 1.0


def test_pareto_front():
    v = [[1, 5, 1], [2, 2, 2], [3, 1, 3], [3, 3, 3], [1, 5, 2], [float("inf"), 0, 0]]
    assert sorted(pareto_front(v).tolist()) == [0, 1, 2]


def _fake_result(values, params):
    from wmr_opt.sim.metrics import METRIC_NAMES
    n = len(values)
    m = {name: [0.0] * n for name in METRIC_NAMES}
    m["diverged"] = [False] * n
    m["torque_variation_Nm_per_s"] = list(values)
    m["max_error_m"] = [v * 1e-6 for v in values]
    return {"metrics": m, "samples": {"params": params, "disturbance_Nm": [[0, 0]] * n,
                                      "amplitude_Nm": [[0, 0]] * n}}


def test_monte_carlo_reports_interior_worst_cases():
    mc = [_fake_result([1.0, 9.0, 3.0], [[1, 2, 3, 4, 0]] * 3)]
    vert = {"summary": {"worst": {"torque_variation_Nm_per_s": 5.0, "max_error_m": 1e-5}}}
    a = mc_analyse(mc, {"max_error_m": 5e-6}, vert)
    assert a["failures"] == 1 and a["samples"] == 3
    worse = {w["metric"] for w in a["worse_than_vertices"]}
    assert "torque_variation_Nm_per_s" in worse and "max_error_m" not in worse
    json.dumps(a)  # JSON-ready
