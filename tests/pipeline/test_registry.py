"""The stage registry: one declaration per stage, every other form checked against it."""

from __future__ import annotations

from pathlib import Path

import pytest

from wmr_opt.commands.run import run_command
from wmr_opt.pipeline.context import StageContext, UndeclaredInputError
from wmr_opt.pipeline.registry import (
    REGISTRY,
    STAGE_NAMES,
    StageDef,
    StudySettings,
    check_registry,
)
from wmr_opt.pipeline.runner import stage_key, stage_keys
from wmr_opt.pipeline.spec import load_run_spec
from wmr_opt.report.run_layout import STAGE_LAYOUTS, STAGES, StageLayout
from wmr_opt.report.run_report import SECTIONS

STUDIES = Path(__file__).resolve().parents[2] / "studies"
SMOKE = STUDIES / "paper_smoke.toml"
TEMPLATES = Path(__file__).resolve().parents[2] / "wmr_opt" / "report" / "templates"


def test_every_stage_has_a_layout_a_run_function_and_an_only_choice():
    assert tuple(s.name for s in REGISTRY) == STAGES == STAGE_NAMES
    assert tuple(s.layout for s in REGISTRY) == STAGE_LAYOUTS
    only = next(p for p in run_command.params if p.name == "only")
    assert tuple(only.type.choices) == STAGE_NAMES
    for stage in REGISTRY:
        assert callable(stage.run_function()), stage.name


def test_every_stage_has_a_report_section_and_template_and_vice_versa():
    anchors = [anchor for anchor, _build in SECTIONS]
    assert len(set(anchors)) == len(anchors)
    assert {s.layout.section for s in REGISTRY} | {"claims"} == set(anchors)
    for stage in REGISTRY:
        assert (TEMPLATES / stage.layout.template).is_file(), stage.name


def test_the_registry_refuses_a_dependency_on_a_later_stage():
    early = StageDef(StageLayout("a", "a", "a", "run/plan.html"), "x:run", StudySettings,
                     depends_on=("b",))
    late = StageDef(StageLayout("b", "b", "b", "run/plan.html"), "x:run", StudySettings)
    with pytest.raises(ValueError, match="'a' depends on b, which do not run before it"):
        check_registry((early, late))
    check_registry((late, early))
    with pytest.raises(ValueError, match="declared twice"):
        check_registry((late, late))
    unknown_path = StageDef(StageLayout("c", "c", "c", "run/plan.html"), "x:run",
                            StudySettings, path_keys=("map",))
    with pytest.raises(ValueError, match=r"path keys \['map'\] are not its keys"):
        check_registry((unknown_path,))


def _ctx(stage: str, tmp_path: Path, results: dict) -> StageContext:
    spec = load_run_spec(SMOKE)
    return StageContext(spec, stage, spec.stages[stage], tmp_path, tmp_path / stage, results)


def test_reading_an_undeclared_stage_fails_loudly(tmp_path):
    results = {"simulate": {"ideal": {}}, "tune": {"tuned": "tuned.toml"}}
    ctx = _ctx("vision", tmp_path, results)
    assert ctx.results["simulate"] == {"ideal": {}}  # declared
    with pytest.raises(UndeclaredInputError, match=r"stage 'vision' read the data of stage "
                                                   r"'tune', which it does not declare"):
        ctx.results.get("tune")
    with pytest.raises(UndeclaredInputError):
        ctx.results["tune"]
    with pytest.raises(UndeclaredInputError):
        "tune" in ctx.results  # noqa: B015 - the lookup itself must fail
    assert list(ctx.results) == ["simulate"]  # the undeclared data are not even held
    deploy = _ctx("deploy", tmp_path, results)
    assert deploy.results.get("tune") == {"tuned": "tuned.toml"}
    with pytest.raises(UndeclaredInputError, match="'simulate'"):
        deploy.results.get("simulate")


def test_reading_the_scenario_undeclared_fails_loudly(tmp_path):
    ctx = _ctx("vision", tmp_path, {})
    with pytest.raises(UndeclaredInputError, match=r"stage 'vision' read the run spec and "
                                                   r"its scenario file"):
        ctx.spec.scenario_tables()
    assert _ctx("plan", tmp_path, {}).spec.scenario_file.is_file()  # declared


def test_a_stage_key_hashes_only_its_declared_inputs(tmp_path):
    spec = load_run_spec(SMOKE)
    keys = stage_keys(spec)
    # vision declares the simulate stage and not the scenario: another scenario with the
    # same simulate key leaves its key alone, another simulate key changes it
    other = load_run_spec(_with_mass(tmp_path, 21.0))
    assert stage_key(other, "vision", keys) == keys["vision"]
    assert stage_key(spec, "vision", {**keys, "simulate": "0" * 64}) != keys["vision"]
    # a stage it does not declare changes nothing; the scenario does for plan
    assert stage_key(spec, "vision", {**keys, "tune": "0" * 64}) == keys["vision"]
    assert stage_key(spec, "deploy", {**keys, "simulate": "0" * 64}) == keys["deploy"]
    assert stage_key(other, "plan", keys) != keys["plan"]


def _with_mass(tmp_path: Path, mass: float) -> Path:
    text = (STUDIES / "paper.toml").read_text()
    assert "mass_kg = 20.6" in text
    for folder in ("maps", "cameras"):
        text = text.replace(f'"{folder}/', f'"{STUDIES}/{folder}/')
    for study in ("gain_sweep", "monte_carlo", "worst_case", "camera_loop", "tune_camera"):
        text = text.replace(f'"{study}', f'"{STUDIES}/{study}')
    path = tmp_path / "paper.toml"
    path.write_text(text.replace("mass_kg = 20.6", f"mass_kg = {mass}"))
    smoke = tmp_path / "paper_smoke.toml"
    smoke.write_text(SMOKE.read_text().replace('extends = "paper.toml"',
                                               f'extends = "{path}"'))
    return smoke


def test_the_docs_stage_table_lists_the_registry_stages_in_order():
    import re

    text = (STUDIES.parent / "docs" / "pipeline.md").read_text()
    rows = re.findall(r"^\| (\w+) \| `\[run\.(\w+)", text, re.M)
    assert [name for name, _table in rows] == list(STAGE_NAMES)
    assert all(name == table for name, table in rows)


def test_files_of_undeclared_stages_fail_loudly(tmp_path):
    deploy = _ctx("deploy", tmp_path, {})
    assert deploy.input_file("tune/study/tuned.toml") == tmp_path / "tune/study/tuned.toml"
    assert deploy.input_file("deploy/wmr_gains.h") == tmp_path / "deploy/wmr_gains.h"
    for rel in ("simulate/ideal/trace.npz", "tuned.toml", "deploy/../plan/path.npz",
                "/etc/passwd"):
        with pytest.raises(UndeclaredInputError, match="outside its folder"):
            deploy.input_file(rel)
