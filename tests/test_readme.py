"""The README's commands run as written, from a fresh copy of ``studies/`` and ``tests/data/``.

Every command line of the README's ```` ```bash ```` blocks is run, except the environment
set-up (``python3 -m venv``, activating the venv, ``pip install``) and the test command
itself. The commands of one block run in order in one temporary folder (a later command may
use an earlier one's output, like ``localize`` uses ``calibrate``'s ``cal.toml``), so nothing
lands in the repository.
"""

from __future__ import annotations

import os
import re
import shlex
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
SETUP_PREFIXES = ("python3 -m venv", "python -m venv", ". .venv/bin/activate",
                  "source .venv/bin/activate", "pip install", "python -m pip install")
TEST_PREFIXES = ("python -m pytest", "pytest")


def readme_blocks(text: str) -> list[list[str]]:
    """The commands of each ```` ```bash ```` block, set-up and test commands removed."""
    blocks = []
    for body in re.findall(r"^```bash\n(.*?)^```", text, flags=re.S | re.M):
        joined = body.replace("\\\n", " ")
        commands = []
        for line in joined.splitlines():
            line = line.strip()
            if not line or line.startswith("#"):
                continue
            for part in (p.strip() for p in line.split("&&")):
                if part and not part.startswith(SETUP_PREFIXES + TEST_PREFIXES):
                    commands.append(part)
        if commands:
            blocks.append(commands)
    return blocks


def _argv(command: str) -> list[str]:
    words = shlex.split(command)
    assert words[0] == "wmr-opt", (
        f"README command {command!r} is not a wmr-opt command; teach tests/test_readme.py "
        "how to run it")
    if words[1] == "run" and "--scale" not in words:
        # the main job as written takes minutes (its time is in the README, measured by
        # benchmarks/bench_run.py); here it runs the same stages at the smoke sizes
        words += ["--scale", "smoke", "--quiet"]
    # wmr_opt/__main__.py makes `python -m wmr_opt` the `wmr-opt` console script.
    return [sys.executable, "-m", "wmr_opt", *words[1:]]


def _params() -> list:
    """One case per block, id'd by its sub-commands."""
    blocks = readme_blocks(README.read_text())
    return [pytest.param(block, id=f"{i}-" + "-".join(shlex.split(c)[1] for c in block))
            for i, block in enumerate(blocks)]


@pytest.fixture()
def fresh_copy(tmp_path: Path) -> Path:
    """A folder laid out like a clone: ``studies/``, ``tests/data/`` and an empty ``reports/``."""
    shutil.copytree(ROOT / "studies", tmp_path / "studies")
    shutil.copytree(ROOT / "tests" / "data", tmp_path / "tests" / "data")
    (tmp_path / "reports").mkdir()
    return tmp_path


def test_extraction_finds_the_readme_commands():
    blocks = readme_blocks(README.read_text())
    commands = [c for block in blocks for c in block]
    assert all(c.startswith("wmr-opt ") for c in commands), commands
    assert "wmr-opt run studies/paper.toml" in commands
    assert "wmr-opt simulate studies/paper.toml --plot reports/paper_figures" in commands
    assert any(c.startswith("wmr-opt calibrate --points tests/data/") for c in commands)
    assert any(c.startswith("wmr-opt localize ") for c in commands)
    assert not any("pytest" in c or "pip " in c or "venv" in c for c in commands)
    sample = "```bash\npython3 -m venv .venv && . .venv/bin/activate && pip install -e . " \
             "&& wmr-opt plan m.toml\npython -m pytest -q\n```\n"
    assert readme_blocks(sample) == [["wmr-opt plan m.toml"]]


# Every block starts fresh interpreters (CasADi, OpenCV, SciPy imports) and the simulate
# block runs the paper's full 20 s closed loop and draws its figures: 5-12 s each on a
# loaded machine, hence ``slow``. They still run in the default suite.
@pytest.mark.slow
@pytest.mark.parametrize("block", _params())
def test_readme_block_runs(block: list[str], fresh_copy: Path):
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(p for p in (str(ROOT), env.get("PYTHONPATH")) if p)
    env["MPLBACKEND"] = "Agg"
    for command in block:
        done = subprocess.run(_argv(command), cwd=fresh_copy, env=env, capture_output=True,
                              text=True, timeout=900, check=False)
        assert done.returncode == _expected_status(command, done.stdout), (
            f"{command!r} exited with {done.returncode}:\n"
            f"{done.stdout[-2000:]}\n{done.stderr[-2000:]}")
        assert done.stdout.strip(), f"{command!r} printed nothing"


def _expected_status(command: str, stdout: str) -> int:
    """0, but for ``wmr-opt run`` the status its printed verdict gives (README: 0, 4, 5)."""
    if shlex.split(command)[1] != "run":
        return 0
    verdict = [line for line in stdout.splitlines() if line.startswith("verdict: ")]
    assert len(verdict) == 1, stdout[-2000:]
    if verdict[0].startswith("verdict: passed"):
        return 0
    failed = verdict[0].removeprefix("verdict: FAILED: ").split(" (passed")[0].split(", ")
    return 5 if failed == ["deployment check"] else 4
