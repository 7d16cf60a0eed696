"""Every table declared with ``config.key()`` gives a scenario's errors for bad input.

For each converted file (map, camera, calibration, homography calibration) an unknown key,
a value of the wrong type and a missing required key each give one line that names the
file and the dotted key and says what was expected (with the unit), in the words of the
one reader (:func:`wmr_opt.config.read_table`), the same words a scenario's tables give.
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from wmr_opt.config import dump_toml
from wmr_opt.errors import ConfigError
from wmr_opt.planning.geometry import load_map
from wmr_opt.sim.scenario import scenario_from_dict
from wmr_opt.vision.localize import load_calibration
from wmr_opt.vision.model import Calibration, Diagnostics
from wmr_opt.vision.sensor import CameraConstants, rotation_from_rpy

ROOT = Path(__file__).resolve().parents[1]
CAMERAS = ROOT / "studies" / "cameras"
MAP = tomllib.loads((ROOT / "studies" / "maps" / "paper_map.toml").read_text())
CAMERA = tomllib.loads((CAMERAS / "paper_usb.toml").read_text())
#: The paper's camera (Table 1) as a Tsai calibration file, with diagnostics.
CALIBRATION = tomllib.loads(Calibration(
    CameraConstants.from_mapping(CAMERA, source=""),
    rotation_from_rpy(*np.radians([5.98, 8.73, -0.02])), np.array([1.49, 2.84, 429.38]),
    7.96, 0.003946, 0.0, 160.0, 120.0, 1.0,
    Diagnostics(("f_mm", "Tz_mm"), np.array([[0.1, 0.05], [0.05, 4.0]]), math.nan, math.inf,
                10.6, True, ("f and Tz",), np.ones(0, bool), "full")).to_toml())
#: The paper's camera calibrated with the homography fallback.
HOMOGRAPHY = tomllib.loads((CAMERAS / "paper_calibration.toml").read_text())


def _set(doc: dict, dotted: str, value: object) -> dict:
    """A deep copy of ``doc`` with ``dotted`` set to ``value`` (deleted if ``...``)."""
    out = tomllib.loads(dump_toml(doc))
    *tables, last = dotted.split(".")
    table = out
    for name in tables:
        table = table[name]
    if value is ...:
        del table[last]
    else:
        table[last] = value
    return out


#: (file name, document, reader, a number key and its unit, a required key)
FILES: list[tuple[str, dict, Callable[[Path], object], str, str, str]] = [
    ("map.toml", MAP, load_map, "speed_mps", "m/s", "goal"),
    ("camera.toml", CAMERA, CameraConstants.from_toml, "dx_mm", "mm", "Cx_px"),
    ("calibration.toml", CALIBRATION, Calibration.load, "calibration.f_mm", "mm",
     "calibration.T_mm"),
    ("calibration.toml", CALIBRATION, load_calibration, "camera.dy_mm", "mm",
     "camera.Ncx"),
    ("homography.toml", HOMOGRAPHY, load_calibration, "homography.Cx_px", "px",
     "homography.H"),
    ("calibration.toml", CALIBRATION, Calibration.load, "diagnostics.tilt_deg", "deg",
     "calibration.R"),
]
IDS = ["map", "camera", "calibration", "calibration-camera", "homography", "diagnostics"]


def _message(tmp_path: Path, name: str, doc: dict, reader: Callable[[Path], object]) -> str:
    path = tmp_path / name
    path.write_text(dump_toml(doc))
    with pytest.raises(ConfigError) as info:
        reader(path)
    message = str(info.value)
    assert "\n" not in message
    assert message.startswith(f"{path}: "), message
    return message[len(f"{path}: "):]


def _scenario_message(dotted: str, value: object) -> str:
    table, name = dotted.split(".")
    with pytest.raises(ConfigError) as info:
        scenario_from_dict({table: {name: value}})
    return str(info.value)


@pytest.mark.parametrize(("name", "doc", "reader", "number", "unit", "required"), FILES,
                         ids=IDS)
def test_the_files_read_before_any_change(tmp_path, name, doc, reader, number, unit,
                                          required):
    path = tmp_path / name
    path.write_text(dump_toml(doc))
    assert reader(path) is not None


@pytest.mark.parametrize(("name", "doc", "reader", "number", "unit", "required"), FILES,
                         ids=IDS)
def test_an_unknown_key_is_named_with_the_known_ones(tmp_path, name, doc, reader, number,
                                                     unit, required):
    prefix = number.rpartition(".")[0]
    typo = f"{prefix}.{number.rpartition('.')[2]}x" if prefix else f"{number}x"
    message = _message(tmp_path, name, _set(doc, typo, 1.0), reader)
    assert message.startswith(f"{typo}: unknown key (known keys here: "), message
    assert number.rpartition(".")[2] in message
    scenario = _scenario_message("controller.gammma", 1.0)
    assert scenario.startswith("controller.gammma: unknown key (known keys here: ")


@pytest.mark.parametrize(("name", "doc", "reader", "number", "unit", "required"), FILES,
                         ids=IDS)
def test_a_wrong_type_names_the_key_the_type_and_the_unit(tmp_path, name, doc, reader,
                                                          number, unit, required):
    message = _message(tmp_path, name, _set(doc, number, "fast"), reader)
    assert message.startswith(f"{number}: expected a {'' if 'diag' in number else 'finite '}"
                              f"number [{unit}]"), message
    assert message.endswith("got 'fast'")
    scenario = _scenario_message("simulation.duration_s", "fast")
    assert scenario.startswith("simulation.duration_s: expected a finite number [s]")
    assert scenario.endswith("got 'fast'")


@pytest.mark.parametrize(("name", "doc", "reader", "number", "unit", "required"), FILES,
                         ids=IDS)
def test_a_missing_required_key_is_named(tmp_path, name, doc, reader, number, unit,
                                         required):
    message = _message(tmp_path, name, _set(doc, required, ...), reader)
    assert message == f"{required}: required key is missing"


def test_a_bad_obstacle_vertex_is_named_by_its_indices(tmp_path):
    obstacles = [list(map(list, poly)) for poly in MAP["obstacles"]]
    obstacles[1][2] = ["x", 1.0]
    message = _message(tmp_path, "map.toml", _set(MAP, "obstacles", obstacles), load_map)
    assert message.startswith("obstacles[1][2]: expected [x, y] finite numbers [m]"), message
    message = _message(tmp_path, "map.toml", _set(MAP, "obstacles", [[[0, 0], [1, 0]]]),
                       load_map)
    assert message.startswith("obstacles[0]: expected a list of at least 3 [x, y] pairs"), \
        message


def test_a_matrix_of_the_wrong_shape_is_named(tmp_path):
    message = _message(tmp_path, "calibration.toml",
                       _set(CALIBRATION, "calibration.R", [[1.0, 0.0], [0.0, 1.0]]),
                       Calibration.load)
    assert message.startswith("calibration.R: expected a 3 x 3 matrix"), message


def test_camera_constants_built_in_python_get_the_same_checks():
    with pytest.raises(ConfigError, match=r"^camera\.dx_mm: expected a finite number \[mm\] "
                                          r"> 0, got -1"):
        CameraConstants(320, 320, -1, 0.015, 160.0, 120.0)
    camera = CameraConstants(320, 320, 0.015, 0.015, 160, 120, width_px=np.int64(320))
    assert camera.Cx_px == 160.0 and isinstance(camera.Cx_px, float)
    assert camera.width_px == 320 and type(camera.width_px) is int


def _spec_message(doc: dict) -> str:
    from wmr_opt.study.spec import spec_from_dict

    with pytest.raises(ConfigError) as info:
        spec_from_dict(doc, base_dir=ROOT / "studies")
    assert "\n" not in str(info.value)
    return str(info.value)


#: (table, a number key and its unit or "" , the study's kind) of the declared spec tables
SPEC_TABLES = [("montecarlo", "sinusoid_frequency_hz", "Hz", "montecarlo"),
               ("worstcase", "maxiter", "", "worstcase"),
               ("tune", "max_peak_torque_Nm", "N m", "tune"),
               ("study", "points_per_task", "", "sweep")]


@pytest.mark.parametrize(("table", "number", "unit", "kind"), SPEC_TABLES)
def test_study_spec_tables_give_the_same_errors(table, number, unit, kind):
    base = {"study": {"kind": kind, "scenario": "paper.toml"}, table: {}}
    if table == "study":
        base = {"study": {"kind": kind, "scenario": "paper.toml"}}
    typo = dict(base, **{table: {**base.get(table, {}), f"{number}x": 1}})
    assert _spec_message(typo).startswith(f"{table}.{number}x: unknown key (known keys "
                                          "here: ")
    wrong = dict(base, **{table: {**base.get(table, {}), number: "many"}})
    expected = "an integer" if not unit else f"a finite number [{unit}]"
    message = _spec_message(wrong)
    assert message.startswith(f"{table}.{number}: expected {expected}"), message
    assert message.endswith("got 'many'")


def test_a_study_without_a_kind_is_named():
    assert _spec_message({"study": {"scenario": "paper.toml"}}) == \
        "study.kind: required key is missing"


def _sweep(**tables: object) -> dict:
    return {"study": {"kind": "sweep", "scenario": "paper.toml"}, **tables}


@pytest.mark.parametrize(("doc", "message"), [
    (_sweep(sweep={"gamma": [5.0, -1.0]}),
     "sweep.gamma[1]: expected a finite number [1/s] > 0, got -1.0"),
    (_sweep(sweep={"gamma": []}),
     "sweep.gamma: expected a non-empty list of candidate values [1/s], got []"),
    (_sweep(sweep={"boundary_layer": [0.1, [0.2]]}),
     "sweep.boundary_layer[1]: expected a number or a list of 2 finite numbers "
     "[m/s, rad/s], each >= 0, got [0.2]"),
    (_sweep(sweep={"gamma": [5.0], "gamma1": [4.0]}),
     "sweep.gamma: give sweep.gamma or sweep.gamma1 / gamma2, not both"),
    (_sweep(criteria={"rms_error_m": "small"}),
     "criteria.rms_error_m: expected a finite number [m] >= 0, got 'small'"),
    ({"study": {"kind": "region", "scenario": "paper.toml"},
      "region": {"torque_limits_Nm": [0.0, "x"]}},
     "region.torque_limits_Nm[1]: expected a finite number [N m] >= 0, got 'x'"),
    ({"study": {"kind": "sweep", "scenario": 3}},
     "study.scenario: expected a string [path of a scenario TOML file], got 3"),
])
def test_grid_criteria_and_study_keys_name_the_element(doc, message):
    assert _spec_message(doc) == message


def test_the_gain_grid_is_declared_from_the_controllers_keys():
    from wmr_opt.config import key_fields
    from wmr_opt.control.smc import SMCConfig
    from wmr_opt.study.axes import GAIN_KEYS
    from wmr_opt.study.spec import SweepKeys

    controller = {name: spec for name, spec, _d, _r in key_fields(SMCConfig)}
    grid = {name: spec for name, spec, _d, _r in key_fields(SweepKeys)}
    assert tuple(grid) == GAIN_KEYS
    for name, spec in grid.items():
        own = controller[name.rstrip("12")]
        assert (spec.unit, spec.minimum, spec.exclusive) == \
            (own.unit, own.minimum, own.exclusive), name


def test_diagnostics_round_trip_with_nan_and_inf(tmp_path):
    path = tmp_path / "calibration.toml"
    path.write_text(dump_toml(CALIBRATION))
    d = Calibration.load(path).diagnostics
    assert d.parameter_names == ("f_mm", "Tz_mm") and d.method == "full"
    assert d.covariance.tolist() == [[0.1, 0.05], [0.05, 4.0]]
    assert math.isnan(d.corr_f_Tz) and d.condition_number == math.inf and d.degenerate
    assert d.warnings == ("f and Tz",)


@pytest.mark.parametrize(("key", "value", "message"), [
    ("covariance", [[1.0, 0.0, 0.0]] * 3, "diagnostics.covariance: expected a 2 x 2 matrix "
     "(one row and column per diagnostics.parameter_names entry), got 3 rows"),
    ("covariance", [[1.0], [0.0, 1.0]], "diagnostics.covariance: expected a square matrix"),
    ("warnings", "one", "diagnostics.warnings: expected a list of strings, got 'one'"),
    ("degenerate", 1, "diagnostics.degenerate: expected true or false, got 1"),
])
def test_bad_diagnostics_are_named(tmp_path, key, value, message):
    got = _message(tmp_path, "calibration.toml", _set(CALIBRATION, f"diagnostics.{key}", value),
                   Calibration.load)
    assert got.startswith(message), got


def test_the_known_keys_name_the_optional_tables(tmp_path):
    message = _message(tmp_path, "map.toml", _set(MAP, "bogus", 1.0), load_map)
    assert message.startswith("bogus: unknown key") and "timing)" in message, message
    no_diagnostics = _set(CALIBRATION, "diagnostics", ...)
    message = _message(tmp_path, "calibration.toml", _set(no_diagnostics, "bogus", {}),
                       Calibration.load)
    assert message == "bogus: unknown key (known keys here: calibration, camera, diagnostics)"
