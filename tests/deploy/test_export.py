"""``wmr-opt deploy export``: the fixed-point gain header."""

from __future__ import annotations

import re
import shutil
import subprocess
from pathlib import Path

import pytest
from click.testing import CliRunner
from hypothesis import given
from hypothesis import strategies as st

from wmr_opt.cli import cli
from wmr_opt.control.smc import CONTROLLER_PARAM_NAMES
from wmr_opt.control.tuned import tuned_document, write_tuned
from wmr_opt.deploy.codegen import MAX_RELATIVE_ERROR, to_fixed
from wmr_opt.deploy.emulator import gain_set_hash
from wmr_opt.deploy.host_firmware import FIRMWARE_DIR, FIRMWARE_SOURCES, STRICT_FLAGS
from wmr_opt.errors import ConfigError
from wmr_opt.sim.scenario import load_scenario

PAPER = Path(__file__).resolve().parents[2] / "studies" / "paper.toml"


def _tuned(tmp_path: Path, passed: bool = True, period: float = 0.001,
           model: str = "ideal") -> tuple[Path, object]:
    scenario = load_scenario(PAPER)
    verification = {"passed": passed,
                    "verified_under": {"control_period_s": period,
                                       "measurement": {"model": model}}}
    doc = tuned_document(scenario.controller, scenario.nominal, scenario.uncertainty,
                         verification, {"study": "test"})
    path = tmp_path / "tuned.toml"
    write_tuned(path, doc)
    return path, scenario


@given(st.floats(min_value=-1e6, max_value=1e6, allow_nan=False).filter(
    lambda v: v == 0 or abs(v) > 1e-12))
def test_fixed_point_within_tolerance(value):
    fx = to_fixed("g", value)
    assert abs(fx.approx - value) <= MAX_RELATIVE_ERROR * abs(value)
    assert -(2 ** (fx.bits - 1)) <= fx.raw < 2 ** (fx.bits - 1)


def test_fixed_point_rejects_non_finite():
    with pytest.raises(ConfigError, match="controller.rho: expected a finite gain"):
        to_fixed("rho", float("inf"))


def test_export_writes_header_that_compiles_and_matches(tmp_path):
    path, scenario = _tuned(tmp_path)
    out = tmp_path / "out"
    done = CliRunner().invoke(cli, ["deploy", "export", str(path), "--out", str(out)])
    assert done.exit_code == 0, done.output
    text = (out / "wmr_gains.h").read_text()
    values = scenario.controller_parameters()
    for name, value in zip(CONTROLLER_PARAM_NAMES, values, strict=True):
        macro = "WMR_GAIN_" + name.upper()
        raw = int(re.search(rf"#define {macro} \((-?\d+)L?\)", text).group(1))
        frac = int(re.search(rf"#define {macro}_FRAC (\d+)", text).group(1))
        assert abs(raw / 2**frac - value) <= 1e-3 * abs(value), name
        assert f"/* {name} = {float(value)!r}" in text
    assert f"#define WMR_GAIN_HASH 0x{gain_set_hash(values):08X}u" in text
    assert "#define WMR_WATCHDOG_MS 100u" in text and "#define WMR_CONTROL_PERIOD_US 1000u" in text
    gcc = shutil.which("gcc")
    if gcc is None:
        pytest.fail("the firmware tests need gcc (apt-get install gcc; .ci/run does)")
    for source in FIRMWARE_SOURCES:
        cmd = [gcc, *STRICT_FLAGS, "-DWMR_HAVE_GAINS_H", f"-I{out}", "-c",
               str(FIRMWARE_DIR / source), "-o", str(tmp_path / "x.o")]
        done = subprocess.run(cmd, capture_output=True, text=True)
        assert done.returncode == 0, done.stderr


@pytest.mark.parametrize(("kwargs", "args", "key"), [
    ({"passed": False}, [], "verification.passed"),
    ({"period": 0.01}, [], "control_period_s: verified at 0.01 s"),
    ({}, ["--control-period", "0.005"], "exported for 0.005 s"),
    ({"model": "encoders"}, [], "measurement.model: verified with 'encoders'"),
])
def test_export_refuses_unverified_or_other_conditions(tmp_path, kwargs, args, key):
    path, _ = _tuned(tmp_path, **kwargs)
    done = CliRunner().invoke(cli, ["deploy", "export", str(path), "--out",
                                    str(tmp_path / "out"), *args])
    assert done.exit_code == 2
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and key in lines[0] and str(path) in lines[0]
    assert not (tmp_path / "out" / "wmr_gains.h").exists()
