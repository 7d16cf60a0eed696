"""The run spec: ``[run]`` tables, scales, ``extends``, and errors that name the key."""

from __future__ import annotations

from pathlib import Path

import pytest

from wmr_opt.errors import ConfigError
from wmr_opt.pipeline.registry import REGISTRY
from wmr_opt.pipeline.spec import load_run_spec
from wmr_opt.report.run_layout import STAGES

STUDIES = Path(__file__).resolve().parents[2] / "studies"


#: Every required key, so that one bad table is the only error.
BASE = """
[run.plan]
map = "m.toml"
[run.vision]
camera = "c.toml"
""" + "".join(f'[run.{s}]\nstudy = "{s}.toml"\n' for s in ("sweep", "montecarlo", "worstcase",
                                                          "camera_sweep", "tune"))


def _spec(tmp_path: Path, text: str, name: str = "spec.toml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def test_paper_spec_resolves_every_stage_with_absolute_paths():
    spec = load_run_spec(STUDIES / "paper.toml")
    assert spec.name == "paper" and spec.scale == "default"
    assert set(spec.stages) == set(STAGES)
    assert Path(spec.stages["sweep"]["study"]) == (STUDIES / "gain_sweep.toml").resolve()
    assert spec.stages["vision"]["frames"] == 40


def test_the_smoke_spec_extends_the_paper_spec_at_the_smoke_scale():
    smoke = load_run_spec(STUDIES / "paper_smoke.toml")
    assert smoke.name == "paper_smoke" and smoke.scale == "smoke"
    assert smoke.scenario_file == (STUDIES / "paper.toml").resolve()
    assert Path(smoke.stages["sweep"]["study"]).name == "gain_sweep_smoke.toml"
    assert smoke.stages["tune"]["tune.refine_evaluations"] == 6
    # --scale overrides the file's choice
    full = load_run_spec(STUDIES / "paper_smoke.toml", scale="full")
    assert full.stages["montecarlo"]["montecarlo.samples"] == 100000
    assert Path(full.stages["sweep"]["study"]).name == "gain_sweep.toml"


@pytest.mark.parametrize("text, message", [
    ("[robot]\nmass_kg = 20.0\n", "expected a [run] table"),
    ('[run]\nscale = "huge"\n', "run.scale"),
    (BASE.replace('map = "m.toml"', 'map = "m.toml"\ntiming = 3'),
     "run.plan.timing: expected a string, got 3"),
    (BASE.replace('camera = "c.toml"', 'camera = "c.toml"\nframes = "many"'),
     "run.vision.frames: expected an integer in [1, 1000], got 'many'"),
    (BASE + '[run.deploy]\nbogus = 1\n', "run.deploy.bogus: unknown key"),
    (BASE + '[run.simulate]\ncamera = 3\n', "run.simulate.camera: expected a table"),
    (BASE + '[run.smoke.nowhere]\nx = 1\n', "run.smoke: expected tables named after stages"),
    ('[run.plan]\ntiming = "optimal"\n', "run.plan.map: required"),
])
def test_bad_run_tables_name_the_key(tmp_path, text, message):
    with pytest.raises(ConfigError, match=message.replace("[", r"\[").replace(".", r"\.")):
        load_run_spec(_spec(tmp_path, text))


def test_extends_refuses_scenario_tables_and_circles(tmp_path):
    base = _spec(tmp_path, '[run]\nextends = "b.toml"\n', "a.toml")
    _spec(tmp_path, '[run]\nextends = "a.toml"\n', "b.toml")
    with pytest.raises(ConfigError, match="extends itself"):
        load_run_spec(base)
    own = _spec(tmp_path, f'[run]\nextends = "{STUDIES / "paper.toml"}"\n[robot]\nmass_kg = 1\n',
                "c.toml")
    with pytest.raises(ConfigError, match="remove the table"):
        load_run_spec(own)


def test_every_stage_declares_help_with_its_keys():
    from wmr_opt.config import key_fields

    for stage in REGISTRY:
        assert stage.name in STAGES
        for key, spec, _default, _required in key_fields(stage.keys):
            assert spec.help, (stage.name, key)
        assert all(stage.tables.values()), stage.name


def test_stage_keys_follow_the_settings_and_scenario_not_other_stages_or_comments(tmp_path):
    from wmr_opt.pipeline.runner import stage_keys

    text = (STUDIES / "paper.toml").read_text().replace('"maps/', f'"{STUDIES}/maps/') \
        .replace('"cameras/', f'"{STUDIES}/cameras/')
    for study in ("gain_sweep", "monte_carlo", "worst_case", "camera_loop", "tune_camera"):
        text = text.replace(f'"{study}', f'"{STUDIES}/{study}')
    path = _spec(tmp_path, text, "paper.toml")
    base = load_run_spec(path)
    keys = stage_keys(base)
    path.write_text(text.replace("hil_duration_s = 5.0", "hil_duration_s = 4.0  # shorter"))
    changed = load_run_spec(path)
    after = stage_keys(changed)
    assert [s for s in STAGES if keys[s] != after[s]] == ["deploy"]
    path.write_text(text.replace("[robot]", "# a comment\n[robot]"))
    assert stage_keys(load_run_spec(path)) == keys
    path.write_text(text.replace("mass_kg = 20.6", "mass_kg = 21.0"))
    # every stage: vision does not read the scenario, but the simulate run it reads does
    assert all(v != keys[s] for s, v in stage_keys(load_run_spec(path)).items())


def test_a_bad_study_override_names_the_run_table(tmp_path):
    from wmr_opt.pipeline.context import StageContext
    from wmr_opt.pipeline.stages import studies

    text = (f'[run]\nextends = "{STUDIES / "paper.toml"}"\n'
            '[run.montecarlo]\n"montecarlo.bogus_key" = 3\n')
    spec = load_run_spec(_spec(tmp_path, text))
    ctx = StageContext(spec, "montecarlo", spec.stages["montecarlo"], tmp_path,
                       tmp_path / "montecarlo", workers=0, show_progress=False)
    ctx.folder.mkdir()
    with pytest.raises(ConfigError, match=r"run\.montecarlo .*montecarlo\.bogus_key: unknown"):
        studies.run(ctx)
    assert not (tmp_path / "montecarlo" / "study").exists()  # nothing ran


def test_the_docs_key_table_is_the_generated_one():
    """Regenerate with WMR_OPT_UPDATE_README=1 python -m pytest tests/pipeline/test_run_spec.py."""
    import os
    import re

    from wmr_opt.pipeline.spec import stage_key_table_markdown

    doc = STUDIES.parent / "docs" / "pipeline.md"
    block = re.compile(r"(<!-- run-keys:begin -->\n)(.*?)(<!-- run-keys:end -->)", re.S)
    text = doc.read_text()
    match = block.search(text)
    assert match, "docs/pipeline.md has no run-keys block"
    generated = stage_key_table_markdown()
    if os.environ.get("WMR_OPT_UPDATE_README") and match.group(2) != generated:
        doc.write_text(text[:match.start(2)] + generated + text[match.end(2):])
        match = block.search(doc.read_text())
    assert match.group(2) == generated, "docs/pipeline.md's key table is out of date"
