import json
import tomllib
from pathlib import Path

import pytest
from scipy.stats import binom

from wmr_opt.errors import ConfigError, StudyError
from wmr_opt.sim.scenario import load_scenario
from wmr_opt.study.montecarlo import analyse as mc_analyse
from wmr_opt.study.montecarlo import clopper_pearson_upper
from wmr_opt.study.spec import load_spec, spec_from_dict
from wmr_opt.study.store import StudyStore
from wmr_opt.study.sweep import pareto_front

STUDIES = Path(__file__).resolve().parents[2] / "studies"


# scenarios for `wmr-opt simulate`, not specs
SCENARIO_FILES = {"paper", "plan_tracking", "rest_to_rest"}
RUN_SPECS = {"paper_smoke"}  # a run spec ([run] extends paper.toml): tests/pipeline


def _matches(written, resolved):
    """A resolved value is what the file wrote (a scalar written for a pair fills both)."""
    if isinstance(written, dict):
        return isinstance(resolved, dict) and all(
            k in resolved and _matches(v, resolved[k]) for k, v in written.items())
    if isinstance(written, list):
        return isinstance(resolved, list) and len(written) == len(resolved) and all(
            _matches(a, b) for a, b in zip(written, resolved, strict=True))
    if isinstance(resolved, list) and len(resolved) == 2 and not isinstance(written, str):
        return resolved == [written, written]
    return written == resolved and type(written) is type(resolved) or (
        isinstance(written, (int, float)) and not isinstance(written, bool)
        and isinstance(resolved, float) and float(written) == resolved)


def _merged(base, over):
    out = {k: dict(v) if isinstance(v, dict) else v for k, v in base.items()}
    for table, values in over.items():
        out[table] = {**out.get(table, {}), **values}
    return out


@pytest.mark.parametrize("name", sorted(p.stem for p in STUDIES.glob("*.toml")
                                        if p.stem not in SCENARIO_FILES | RUN_SPECS))
def test_shipped_specs_resolve_to_what_they_say(name):
    written = tomllib.loads((STUDIES / f"{name}.toml").read_text())
    spec = load_spec(STUDIES / f"{name}.toml")
    res = spec.resolved
    kind = written["study"]["kind"]
    assert spec.kind == kind and res["study"]["kind"] == kind
    assert res["study"]["name"] == written["study"].get("name", name)
    # every kind-specific key the file sets is resolved to its value ([sweep] feeds a tune)
    for table, values in written.items():
        if table in ("study", "scenario"):
            continue
        target = "criteria" if table == "criteria" else kind
        if table == "sweep":  # scenario axes: resolved under "axes", by name
            axes = res[target].get("axes", {})
            for key, val in list(values.items()):
                if "." in key:
                    assert axes[key]["values"] == val, key
                    values.pop(key)
            for name_, axis in values.pop("axes", {}).items():
                assert axes[name_]["labels"] == axis["labels"], name_
                assert [axes[name_]["settings"][lab] for lab in axis["labels"]] == \
                    axis["values"], name_
        assert _matches(values, res[target]), (table, values, res[target])
        assert _matches(values, spec.params if target == kind else spec.criteria)
    # the scenario is the referenced file, resolved, with the spec's overrides on top
    base = load_scenario(STUDIES / written["study"]["scenario"]).resolved
    expected = _merged(base, written.get("scenario", {}))
    assert _matches(expected, res["scenario"]), name
    assert set(res["scenario"]) == set(base)
    assert len(spec.hash) == 64 and spec.hash == load_spec(STUDIES / f"{name}.toml").hash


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


def test_shared_reads_decode_each_row_once_and_see_every_commit(tmp_path):
    with StudyStore(tmp_path, "a" * 64, {"study": {"name": "one"}}, "v1") as st:
        st.register("mc", [("p0", {"seed": 0}), ("p1", {"seed": 1})])
        st.commit_result("p0", {"metrics": [1.0, 2.0]}, 0.1)
        plain = [r.result for r in st.points(stage="mc")]
        assert plain == [{"metrics": [1.0, 2.0]}, None]
        with st.shared_reads():
            first = st.points(stage="mc")
            again = st.points(stage="mc", status="done")
            assert again[0] is first[0]  # decoded once: the same record
            assert first[0].result == {"metrics": [1.0, 2.0]} and first[1].result is None
            st.commit_result("p1", {"metrics": [3.0]}, 0.1)  # a commit is a new attempt
            st.commit_result("p0", {"metrics": [4.0]}, 0.1)
            now = st.points(stage="mc")
            assert [r.result for r in now] == [{"metrics": [4.0]}, {"metrics": [3.0]}]
            assert now[0] is not first[0] and [r.attempts for r in now] == [2, 1]
        outside = st.points(stage="mc")
        assert outside[0] is not now[0] and outside[0].result == {"metrics": [4.0]}
