import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from wmr_opt.cli import cli
from wmr_opt.config import dump_toml
from wmr_opt.model.params import PARAMETER_NAMES
from wmr_opt.sim.metrics import METRIC_NAMES
from wmr_opt.sim.scenario import scenario_from_dict

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "studies" / "paper.toml"


def _run(args):
    return CliRunner().invoke(cli, args, catch_exceptions=False)


def test_paper_json_has_every_metric():
    res = _run(["simulate", str(PAPER), "--json"])
    assert res.exit_code == 0, res.output
    out = json.loads(res.output)
    assert out["samples"] == 1 and out["elapsed_s"] > 0
    assert set(METRIC_NAMES) <= set(out["metrics"])
    assert out["metrics"]["diverged"] == [False]
    assert out["metrics"]["t_settle_1mm_s"][0] < 3.0


def test_batch_samples_first_is_nominal(tmp_path):
    text = PAPER.read_text() + "\n[samples]\ncount = 50\nseed = 4\n"
    f = tmp_path / "batch.toml"
    f.write_text(text)
    out = json.loads(_run(["simulate", str(f), "--json"]).output)
    single = json.loads(_run(["simulate", str(PAPER), "--json"]).output)
    assert out["samples"] == 50 and len(out["metrics"]["rms_error_m"]) == 50
    assert out["metrics"]["rms_error_m"][0] == pytest.approx(single["metrics"]["rms_error_m"][0])
    assert len(set(out["metrics"]["rms_error_m"])) > 40  # the samples differ
    # the draw of the resolved scenario lies in its box; the first sample is the robot
    scn = scenario_from_dict(out["scenario"], base_dir=PAPER.parent)
    plants = scn.plants()
    nom, w = scn.nominal.as_vector(), scn.uncertainty.relative_half_widths
    assert len(plants) == 50
    assert np.all(plants.params >= nom * (1 - w)) and np.all(plants.params <= nom * (1 + w))
    assert np.all(np.abs(plants.disturbance_Nm[1:]) <= scn.uncertainty.d_max_Nm)
    assert plants.params[0] == pytest.approx(scn.robot.as_vector(), rel=0)
    assert np.all(plants.params[1:, :4] != nom[:4])  # drawn, not the nominal
    # ... and it is what the CLI simulated: a sample rerun alone gives its metrics
    for i in (1, 37):
        doc = json.loads(json.dumps(out["scenario"]))
        doc["robot"] = dict(zip(PARAMETER_NAMES, plants.params[i].tolist(), strict=True))
        doc["disturbance"]["constant_Nm"] = plants.disturbance_Nm[i].tolist()
        doc["samples"]["count"] = 1
        one = tmp_path / f"sample{i}.toml"
        one.write_text(dump_toml(doc))
        alone = json.loads(_run(["simulate", str(one), "--json"]).output)
        for name in ("rms_error_m", "max_error_m", "peak_wheel_torque_Nm"):
            assert alone["metrics"][name][0] == pytest.approx(out["metrics"][name][i],
                                                              rel=1e-9), (i, name)


def test_plot_writes_figures_and_resolved_scenario(tmp_path):
    res = _run(["simulate", str(PAPER), "--plot", str(tmp_path / "rep")])
    assert res.exit_code == 0, res.output
    files = {p.name for p in (tmp_path / "rep").iterdir()}
    for n in range(11, 20):
        assert any(f.startswith(f"fig{n}_") and f.endswith(".png") for f in files), n
    assert {"metrics.json", "scenario.resolved.toml"} <= files
    # the resolved scenario is itself a valid scenario that reproduces the run
    again = json.loads(_run(["simulate", str(tmp_path / "rep" / "scenario.resolved.toml"),
                             "--json"]).output)
    first = json.loads((tmp_path / "rep" / "metrics.json").read_text())
    assert again["metrics"]["rms_error_m"] == first["metrics"]["rms_error_m"]


BAD = [
    ("[robot]\nmass_kg = -1.0\n", "robot.mass_kg"),
    ("[robot]\nwheel_radius_m = 0.0\n", "robot.wheel_radius_m"),
    ("[robot]\nmass = 20.0\n", "robot.mass"),
    ("[controller]\ngamma = \"fast\"\n", "controller.gamma"),
    ("[controller]\nrho = nan\n", "controller.rho"),
    ("[simulation]\nstep_s = 0.0007\n", "simulation.step_s"),
    ("[simulation]\nduration_s = inf\n", "simulation.duration_s"),
    ("[reference]\nkind = \"spiral\"\n", "reference.kind"),
    ("[reference]\nkind = \"circle\"\npoints_m = [[0, 0]]\n", "reference.points_m"),
    ("[samples]\ncount = 0\n", "samples.count"),
    ("[unknown_table]\nx = 1\n", "unknown_table"),
    ("[robot\n", "not valid TOML"),
]


@pytest.mark.parametrize("text, key", BAD, ids=[k for _, k in BAD])
def test_bad_scenarios_exit_2_with_one_line(tmp_path, text, key):
    f = tmp_path / "bad.toml"
    f.write_text(text)
    res = CliRunner().invoke(cli, ["simulate", str(f)])
    assert res.exit_code == 2, res.output
    lines = [ln for ln in res.output.splitlines() if ln.strip()]
    assert len(lines) == 1 and key in lines[0], res.output
    assert "Traceback" not in res.output


def test_console_script_reports_bad_input_without_traceback(tmp_path):
    f = tmp_path / "bad.toml"
    f.write_text("[robot]\nmass_kg = -1.0\n")
    done = subprocess.run([sys.executable, "-m", "wmr_opt", "simulate", str(f)],
                          capture_output=True, text=True)
    assert done.returncode == 2
    assert "robot.mass_kg" in done.stderr and "Traceback" not in done.stderr
    missing = subprocess.run([sys.executable, "-m", "wmr_opt", "simulate",
                              str(tmp_path / "nope.toml")], capture_output=True, text=True)
    assert missing.returncode == 2 and "does not exist" in missing.stderr


def test_tracking_a_planned_path(tmp_path):
    res = _run(["simulate", str(ROOT / "studies" / "plan_tracking.toml"), "--json"])
    assert res.exit_code == 0, res.output
    out = json.loads(res.output)
    assert out["metrics"]["diverged"] == [False]
    assert out["metrics"]["max_error_m"][0] < 1e-3
    assert out["scenario"]["reference"]["kind"] == "plan"
    bad = tmp_path / "bad.toml"
    bad.write_text('[reference]\nkind = "plan"\nmap = "nowhere.toml"\n')
    res = CliRunner().invoke(cli, ["simulate", str(bad)])
    assert res.exit_code == 2 and "reference.map" in res.output


@pytest.mark.parametrize("columns", [80, 140])
def test_a_batch_table_is_whole_at_its_width_with_no_warning_and_no_nan(tmp_path, columns):
    f = tmp_path / "batch.toml"
    f.write_text(PAPER.read_text().split("# --- The whole job")[0]
                 + "[samples]\ncount = 200\n")
    env = {**os.environ, "COLUMNS": str(columns),
           "PYTHONWARNINGS": "error::RuntimeWarning"}
    done = subprocess.run([sys.executable, "-m", "wmr_opt", "simulate", str(f)],
                          capture_output=True, text=True, env=env, timeout=300)
    assert done.returncode == 0, done.stderr
    assert "Warning" not in done.stderr, done.stderr
    lines = done.stdout.splitlines()
    assert max(len(line) for line in lines) <= columns
    cells = [[c.strip() for c in ln.split("│")[1:-1]] for ln in lines if ln.startswith("│")]
    rows = {row[0]: row[1:] for row in cells if row[0]}
    assert set(METRIC_NAMES) <= set(rows)  # every name whole, in the first column
    assert rows["diverged_at_s"][:4] == ["inf"] * 4  # none diverged: inf, never nan
    assert "nan" not in done.stdout
    meaning = "time of divergence [s] (inf if it did not diverge)"
    assert meaning in " ".join(" ".join(ln.replace("│", " ").split()) for ln in lines)
