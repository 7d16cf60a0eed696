"""The run spec: ``[run]`` tables, scales, ``extends``, and errors that name the key."""

from __future__ import annotations

from pathlib import Path

import pytest

from wmr_opt.errors import ConfigError
from wmr_opt.pipeline.spec import STAGE_KEYS, load_run_spec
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
     "run.plan.timing: expected str"),
    (BASE.replace('camera = "c.toml"', 'camera = "c.toml"\nframes = "many"'),
     "run.vision.frames: expected int"),
    (BASE + '[run.deploy]\nbogus = 1\n', "run.deploy.bogus: unknown key"),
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
    for stage, keys in STAGE_KEYS.items():
        assert stage in STAGES
        for key, (_kind, _default, help_text) in keys.items():
            assert help_text, (stage, key)
