"""A scenario whose camera noise comes from a calibration: ``position_noise_mm = "calibration"``."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

from wmr_opt.errors import ConfigError
from wmr_opt.sim.scenario import load_scenario, scenario_from_dict

PAPER_CALIBRATION = (Path(__file__).resolve().parents[2] / "studies" / "cameras"
                     / "paper_calibration.toml")

#: A 2 s run inside the paper camera's view (about x -0.14..0.125, y -0.1..0.1 in the
#: calibration's floor frame taken in metres): a 5 cm circle from the floor origin.
SCENARIO = """
[controller]
boundary_layer = [0.1, 0.3]

[reference]
kind = "circle"
center_m = [0.0, 0.05]
radius_m = 0.05
speed_mps = 0.02

[initial]
position_m = [0.0, 0.0]
heading_deg = 0.0

[simulation]
duration_s = 2.0
rms_after_s = 1.0

[measurement]
camera_rate_hz = 30.0
latency_s = 0.04
position_noise_mm = {noise}
calibration = "{calibration}"
pixel_noise_px = 0.5
heading_noise_deg = 0.5
encoder_counts_per_rev = 2000
seed = 3

[estimator]
kind = "ekf"
predict = true
"""


def write_scenario(folder: Path, noise: str, calibration: str) -> Path:
    """The scenario file in ``folder`` with the given noise and calibration keys."""
    path = folder / "scenario.toml"
    path.write_text(SCENARIO.format(noise=noise, calibration=calibration))
    return path


def test_calibration_noise_scenario_loads_and_runs(tmp_path):
    shutil.copy(PAPER_CALIBRATION, tmp_path / "camera.toml")
    scenario = load_scenario(write_scenario(tmp_path, '"calibration"', "camera.toml"))
    # the relative path is taken from the scenario's folder
    assert Path(scenario.measurement.calibration) == tmp_path / "camera.toml"
    loop = scenario.camera_loop()
    assert loop is not None
    grid = loop.grid
    assert grid.factors_m.shape[2] == 3 and min(grid.factors_m.shape[:2]) > 1
    # the map over the reference's box (+0.5 m) grows away from the camera: at 0.5 px,
    # 0.4 mm under it, more at the edges
    std = np.sqrt(0.5 * np.sum(grid.factors_m ** 2, axis=2))
    assert 0.35e-3 < std.min() < 0.45e-3 < std.max()
    result = scenario.run()
    m = result.metrics
    assert result.n_samples == 1 and result.trace is not None
    assert not m["diverged"][0]
    est = m["estimate_position_rms_m"][0]
    assert np.isfinite(est) and 0 < est < 1e-3  # measured 0.30 mm
    assert m["rms_error_m"][0] < 1e-3  # measured 0.11 mm

    # the same run with a noiseless camera: the calibration's noise is what the
    # estimate's error comes from (measured 0.06 mm)
    quiet = load_scenario(write_scenario(tmp_path, "0.0", "camera.toml")).run()
    assert quiet.metrics["estimate_position_rms_m"][0] < 0.5 * est


def test_missing_calibration_file_is_a_config_error(tmp_path):
    path = write_scenario(tmp_path, '"calibration"', "no_such_camera.toml")
    with pytest.raises(ConfigError, match=r"measurement\.calibration") as err:
        load_scenario(path)
    assert "no_such_camera.toml" in str(err.value)


def test_calibration_noise_without_a_file_is_a_config_error():
    data = {"measurement": {"camera_rate_hz": 30.0, "position_noise_mm": "calibration"}}
    with pytest.raises(ConfigError, match=r"measurement\.calibration"):
        scenario_from_dict(data)
