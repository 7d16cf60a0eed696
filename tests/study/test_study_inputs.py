"""Study point ids track every input: the code that computes results and the files read."""

import shutil
from pathlib import Path

import pytest

import wmr_opt
from wmr_opt.config import dump_toml
from wmr_opt.errors import ConfigError, StudyError
from wmr_opt.sim.scenario import scenario_from_dict
from wmr_opt.study.runner import run_study
from wmr_opt.study.spec import load_spec
from wmr_opt.study.store import StudyStore
from wmr_opt.study.version import result_sources

STUDIES = Path(__file__).resolve().parents[2] / "studies"


def test_code_version_covers_every_package_that_computes_results():
    root = Path(wmr_opt.__file__).parent.parent
    names = {f.relative_to(root).as_posix() for f in result_sources()}
    for needed in ("wmr_opt/config.py", "wmr_opt/trajectory.py", "wmr_opt/planning/search.py",
                   "wmr_opt/planning/geometry.py", "wmr_opt/vision/localize.py",
                   "wmr_opt/sim/kernel.py", "wmr_opt/sim/scenario.py",
                   "wmr_opt/control/smc.py", "wmr_opt/model/params.py",
                   "wmr_opt/study/stages.py"):
        assert needed in names
    assert any(n.startswith("wmr_opt/planning/smoothing") for n in names)
    assert not any(n.startswith(("wmr_opt/commands/", "wmr_opt/report/", "wmr_opt/pipeline/"))
                   for n in names)  # the pipeline keys its stages with pipeline_version()


def _plan_study(folder: Path) -> Path:
    """A two-point sweep tracking a planned path, with its own copy of the map."""
    (folder / "maps").mkdir()
    shutil.copy(STUDIES / "maps" / "paper_map.toml", folder / "maps" / "paper_map.toml")
    shutil.copy(STUDIES / "maps" / "paper_map.toml", folder / "maps" / "unused_map.toml")
    scenario = {"reference": {"kind": "plan", "map": "maps/paper_map.toml"},
                "initial": {"position_m": [0.25, 0.25], "heading_deg": 0.0},
                "controller": {"boundary_layer": [0.005, 0.01]},
                "simulation": {"duration_s": 1.0, "rms_after_s": 0.5}}
    (folder / "scenario.toml").write_text(dump_toml(scenario))
    spec = {"study": {"kind": "sweep", "scenario": "scenario.toml"},
            "sweep": {"gamma": [4.0, 5.0]}}
    (folder / "spec.toml").write_text(dump_toml(spec))
    return folder / "spec.toml"


@pytest.mark.slow
def test_editing_the_map_changes_the_study_and_an_unrelated_file_does_not(tmp_path):
    spec_file = _plan_study(tmp_path)
    out = tmp_path / "out"
    first = run_study(load_spec(spec_file), out, workers=0, show_progress=False)
    assert first.complete and first.computed == 2
    resolved = load_spec(spec_file).scenario
    assert len(resolved["reference"]["map_sha256"]) == 64

    # a file the scenario does not read: nothing is recomputed
    unused = tmp_path / "maps" / "unused_map.toml"
    unused.write_text(unused.read_text().replace("goal = [2.75, 2.15]", "goal = [2.7, 2.1]"))
    again = run_study(load_spec(spec_file), out, workers=0, show_progress=False)
    assert again.complete and again.computed == 0

    # the map itself: the stored results no longer describe it
    used = tmp_path / "maps" / "paper_map.toml"
    used.write_text(used.read_text().replace("goal = [2.75, 2.15]", "goal = [2.7, 2.1]"))
    changed = load_spec(spec_file)
    assert changed.scenario["reference"]["map_sha256"] != resolved["reference"]["map_sha256"]
    with pytest.raises(StudyError):
        run_study(changed, out, workers=0, show_progress=False)
    with StudyStore(out) as store:
        old_ids = {r.id for r in store.points()}
    fresh = run_study(changed, out, workers=0, show_progress=False, fresh=True)
    assert fresh.complete and fresh.computed == 2
    with StudyStore(out) as store:
        assert not old_ids & {r.id for r in store.points()}  # new ids for the new map

    # a worker handed the old resolved scenario refuses the changed map
    with pytest.raises(ConfigError, match="reference.map_sha256: the map file .* changed"):
        scenario_from_dict(resolved)
