"""The README's Python quickstart runs as written: its ```` ```python ```` blocks, in order.

They make one script, run from the project's root in a new interpreter, as a user's plain
script is: no ``if __name__ == "__main__":`` guard, and only the names ``wmr_opt`` exports
(``wmr_opt.__all__``) besides the standard library. Its printed numbers are checked
against the files it reads, and it leaves nothing in the repository.
"""

from __future__ import annotations

import ast
import math
import re
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

import wmr_opt

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
NUMBER = r"([-+0-9.einf]+)"


def quickstart() -> str:
    """The ```` ```python ```` blocks of the README's "Python quickstart", joined in order."""
    text = README.read_text()
    section = text.split("\n## Python quickstart\n", 1)[1].split("\n## ", 1)[0]
    blocks = re.findall(r"^```python\n(.*?)^```", section, flags=re.S | re.M)
    assert blocks, "the README's Python quickstart has no ```python block"
    assert len(blocks) == len(re.findall(r"^```python", text, flags=re.M)), \
        "a ```python block outside the quickstart section"
    return "\n".join(blocks)


def foreign_names(source: str) -> list[str]:
    """Imports and ``wmr_opt`` attributes the script uses beyond the stdlib and ``__all__``."""
    tree = ast.parse(source)
    exported = set(wmr_opt.__all__)
    aliases = set()
    bad = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                if alias.name == "wmr_opt":
                    aliases.add(alias.asname or alias.name)
                elif alias.name.split(".")[0] not in sys.stdlib_module_names:
                    bad.append(f"import {alias.name}")
        elif isinstance(node, ast.ImportFrom):
            if node.module == "wmr_opt":
                bad += [f"from wmr_opt import {a.name}" for a in node.names
                        if a.name not in exported]
            elif (node.module or "").split(".")[0] not in sys.stdlib_module_names:
                bad.append(f"from {node.module} import ...")
    for node in ast.walk(tree):
        if isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name) \
                and node.value.id in aliases and node.attr not in exported:
            bad.append(f"wmr_opt.{node.attr}")
    return bad


def test_the_quickstart_uses_only_exported_names_and_no_main_guard():
    source = quickstart()
    assert foreign_names(source) == []
    assert "__name__" not in source  # a plain script: no `if __name__ == "__main__":`
    assert len(source.splitlines()) <= 30


def test_the_name_check_catches_what_it_should():
    assert foreign_names("import wmr_opt\nwmr_opt.plan_path\nimport tempfile") == []
    assert foreign_names("import wmr_opt.study.runner") == ["import wmr_opt.study.runner"]
    assert foreign_names("import wmr_opt as w\nw.sim") == ["wmr_opt.sim"]
    assert foreign_names("from wmr_opt import cli") == ["from wmr_opt import cli"]
    assert foreign_names("import numpy") == ["import numpy"]


def _git_status() -> str:
    return subprocess.run(["git", "status", "--porcelain", "--untracked-files=all"],
                          cwd=ROOT, capture_output=True, text=True, check=True).stdout


@pytest.mark.slow
@pytest.mark.integration
def test_the_quickstart_runs_as_one_script_from_the_project_root(tmp_path):
    script = tmp_path / "quickstart.py"  # a file: spawned workers could re-run it
    script.write_text(quickstart())
    before = _git_status()
    done = subprocess.run([sys.executable, str(script)], cwd=ROOT, capture_output=True,
                          text=True, timeout=900)
    assert done.returncode == 0, done.stderr
    assert "Traceback" not in done.stderr
    assert _git_status() == before  # study output went to a temporary folder
    lines = done.stdout.splitlines()
    assert len(lines) == 3, done.stdout  # each line once: no worker re-ran the script

    plan_map = tomllib.loads((ROOT / "studies/maps/paper_map.toml").read_text())
    length_m, method, duration_s = re.fullmatch(
        rf"plan: {NUMBER} m \((\w+)\), {NUMBER} s", lines[0]).groups()
    straight_m = math.dist(plan_map["start"], plan_map["goal"])
    assert straight_m < float(length_m) < 2 * straight_m
    assert method in ("cubic", "circles", "fillet", "polyline")
    assert float(duration_s) >= float(length_m) / plan_map["speed_mps"]

    scenario = tomllib.loads((ROOT / "studies/plan_tracking.toml").read_text())
    error_mm, torque_Nm = map(float, re.fullmatch(
        rf"tracking: max error {NUMBER} mm, peak torque {NUMBER} N m", lines[1]).groups())
    assert 0 < error_mm < 10  # tracks the plan within a centimetre
    assert 0 < torque_Nm <= scenario["controller"]["wheel_torque_limit_Nm"]

    spec = tomllib.loads((ROOT / "studies/quickstart_montecarlo.toml").read_text())
    backend, v_failed, v_total, failed, samples, upper = re.fullmatch(
        rf"monte carlo \((\w+)\): (\d+) of (\d+) vertices and (\d+) of (\d+) samples "
        rf"failed; failure probability below {NUMBER} at 95 % confidence", lines[2]).groups()
    assert backend == "local"  # worker processes, from a script without a guard
    assert int(v_total) == 2 ** 6  # mass, yaw inertia, wheel radius, half-track, d1, d2
    assert 0 <= int(v_failed) <= int(v_total)
    assert int(samples) == spec["montecarlo"]["samples"]
    assert 0 <= int(failed) <= int(samples)
    assert int(failed) / int(samples) <= float(upper) <= 1
