"""The documented commands run as written, and print and write what they should.

Every command line of the ```` ```bash ```` blocks of ``README.md`` and of every page of
``docs/`` is run, except the environment set-up (``python3 -m venv``, activating the venv,
``pip install``) and the test command itself. The commands of one block run in order in one
temporary folder laid out like a clone (a fresh copy of ``studies/`` and ``tests/data/``; a
later command may use an earlier one's output, like ``localize`` uses ``calibrate``'s
``cal.toml``), so nothing lands in the repository.

Each command must have its expected output in :data:`EXPECTED` (a line it prints, a number it
reports, a file it writes): a command added to a page without one fails
:func:`test_every_documented_command_has_its_checks`.
"""

from __future__ import annotations

import json
import math
import os
import re
import shlex
import shutil
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
PAGES = [README, *sorted((ROOT / "docs").glob("*.md"))]
SETUP_PREFIXES = ("python3 -m venv", "python -m venv", ". .venv/bin/activate",
                  "source .venv/bin/activate", "pip install", "python -m pip install")
TEST_PREFIXES = ("python -m pytest", "pytest")

#: A check of one command's run: its stdout and the folder it ran in; raises AssertionError.
Check = Callable[[str, Path], None]


def prints(pattern: str) -> Check:
    """The command prints a line matching ``pattern`` (a regular expression)."""
    def check(stdout: str, folder: Path) -> None:
        assert re.search(pattern, stdout, flags=re.M), f"no line matches {pattern!r}"
    return check


def writes(*paths: str) -> Check:
    """The command writes each of ``paths`` (relative to its folder), not empty."""
    def check(stdout: str, folder: Path) -> None:
        for path in paths:
            target = folder / path
            assert target.exists(), f"{path} was not written"
            assert target.is_dir() or target.stat().st_size > 0, f"{path} is empty"
    return check


def number_below(pattern: str, bound: float) -> Check:
    """The number that ``pattern``'s first group matches is finite and below ``bound``."""
    def check(stdout: str, folder: Path) -> None:
        match = re.search(pattern, stdout, flags=re.M)
        assert match, f"no line matches {pattern!r}"
        value = float(match.group(1))
        assert math.isfinite(value) and value < bound, f"{pattern!r}: {value} >= {bound}"
    return check


def localizes_the_grid(tolerance_mm: float) -> Check:
    """``localize --json`` maps Willson's four pixels to their grid points within a tolerance."""
    grid = [(10.0, 10.0), (30.0, 30.0), (90.0, 90.0), (190.0, 190.0)]

    def check(stdout: str, folder: Path) -> None:
        points = json.loads(stdout)["points"]
        assert len(points) == len(grid), points
        for point, (x, y) in zip(points, grid, strict=True):
            error = math.hypot(point["x_mm"] - x, point["y_mm"] - y)
            assert error < tolerance_mm, f"pixel of ({x}, {y}) mm localised {error:.3f} mm off"
    return check


def the_report_path_last(out: str) -> Check:
    """``wmr-opt run``: its verdict, then the report's path as the last line; both pages."""
    def check(stdout: str, folder: Path) -> None:
        lines = stdout.strip().splitlines()
        assert lines[-1] == f"report: {out}/index.html", lines[-3:]
        assert any(line.startswith("verdict: ") for line in lines), lines[-5:]
        for page in ("index.html", "summary.md"):
            text = (folder / out / page).read_text()
            assert "verdict" in text.lower(), f"{out}/{page} does not give the verdict"
    return check


#: What each documented command must print and write (README's claims where it makes one).
EXPECTED: dict[str, list[Check]] = {
    "wmr-opt run studies/paper.toml": [the_report_path_last("reports/paper")],
    "wmr-opt simulate studies/paper.toml --plot reports/paper_figures": [
        number_below(r"^│ max_error_m\s*│\s*(\S+)", 1e-3),
        prints(r"^figures, metrics.json and scenario.resolved.toml in reports/paper_figures$"),
        writes(*(f"reports/paper_figures/{name}" for name in (
            "fig11_tracking_errors.png", "fig19_wheel_speeds_6s.png", "metrics.json",
            "scenario.resolved.toml")))],
    "wmr-opt plan studies/maps/paper_map.toml --plot reports/paper_map.png": [
        prints(r"^shortest path: \d+ points, [0-9.]+ m; smoothed \(\w[\w -]*\): [0-9.]+ m"),
        prints(r"^figure: reports/paper_map.png$"), writes("reports/paper_map.png")],
    "wmr-opt analyze studies/examples/camera_25hz.toml --no-borders": [
        prints(r"^scenario plant: stable, spectral radius"),
        prints(r"^worst corner \d+ of 64 .*64 corners stable\): stable"),
        prints(r"^  gain margin \(loop broken at the torques\): .*both [0-9.]+")],
    "wmr-opt simulate studies/examples/camera_25hz.toml": [
        # docs/scenarios.md: "with predict = true they track it within 4 mm"
        number_below(r"^│ max_error_m\s*│\s*(\S+)", 4e-3),
        prints(r"^│ diverged\s*│\s*0 of 1")],
    "wmr-opt calibrate --points tests/data/calibration/tsai/cc_cd.dat --camera "
    "studies/cameras/willson_star1.toml --full --out cal.toml": [
        prints(r"^method: full\s+points: 100$"),
        number_below(r"^distorted image plane error: .* rms ([0-9.]+) px", 0.2),
        writes("cal.toml")],
    # docs/camera.md: "within about 0.2 mm of their grid points"
    "wmr-opt localize --calibration cal.toml --pixels studies/examples/pixels.txt --json": [
        localizes_the_grid(0.2)],
    "wmr-opt study run studies/monte_carlo_smoke.toml --out reports/mc_smoke": [
        prints(r"^monte_carlo_smoke: (\d+) of \1 points done, 0 failed, 0 pending"),
        prints(r"^report: reports/mc_smoke/report/index.html$"),
        writes("reports/mc_smoke/store.sqlite", "reports/mc_smoke/summary.json",
               "reports/mc_smoke/report/index.html")],
    "wmr-opt study status reports/mc_smoke": [
        prints(r"^monte_carlo_smoke: total (\d+), done \1, failed 0, pending 0$")],
}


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


def documented_blocks() -> list[tuple[str, list[str]]]:
    """(page, commands) of every ```` ```bash ```` block of the README and of ``docs/``."""
    return [(page.relative_to(ROOT).as_posix(), block) for page in PAGES
            for block in readme_blocks(page.read_text())]


def _argv(command: str) -> list[str]:
    words = shlex.split(command)
    assert words[0] == "wmr-opt", (
        f"documented command {command!r} is not a wmr-opt command; teach "
        "tests/test_readme.py how to run it")
    if words[1] == "run" and "--scale" not in words:
        # the main job as written takes minutes (its time is in the README, measured by
        # benchmarks/bench_run.py); here it runs the same stages at the smoke sizes
        words += ["--scale", "smoke", "--quiet"]
    # wmr_opt/__main__.py makes `python -m wmr_opt` the `wmr-opt` console script.
    return [sys.executable, "-m", "wmr_opt", *words[1:]]


def _params() -> list:
    """One case per block, id'd by its page and its sub-commands."""
    return [pytest.param(block, id=f"{page}-{i}-" + "-".join(shlex.split(c)[1] for c in block))
            for i, (page, block) in enumerate(documented_blocks())]


@pytest.fixture()
def fresh_copy(tmp_path: Path) -> Path:
    """A folder laid out like a clone: ``studies/``, ``tests/data/`` and an empty ``reports/``."""
    shutil.copytree(ROOT / "studies", tmp_path / "studies")
    shutil.copytree(ROOT / "tests" / "data", tmp_path / "tests" / "data")
    (tmp_path / "reports").mkdir()
    return tmp_path


def test_extraction_finds_the_documented_commands():
    commands = [c for _page, block in documented_blocks() for c in block]
    assert all(c.startswith("wmr-opt ") for c in commands), commands
    readme = [c for block in readme_blocks(README.read_text()) for c in block]
    assert "wmr-opt run studies/paper.toml" in readme
    assert "wmr-opt simulate studies/paper.toml --plot reports/paper_figures" in readme
    assert any(c.startswith("wmr-opt calibrate --points tests/data/") for c in commands)
    assert any(c.startswith("wmr-opt localize ") for c in commands)
    assert any(c.startswith("wmr-opt study run ") for c in commands)
    assert not any("pytest" in c or "pip " in c or "venv" in c for c in commands)
    sample = "```bash\npython3 -m venv .venv && . .venv/bin/activate && pip install -e . " \
             "&& wmr-opt plan m.toml\npython -m pytest -q\n```\n"
    assert readme_blocks(sample) == [["wmr-opt plan m.toml"]]


def test_every_documented_command_has_its_checks():
    commands = {c for _page, block in documented_blocks() for c in block}
    unchecked = sorted(commands - set(EXPECTED))
    assert not unchecked, ("documented commands with no expected output in "
                           f"tests/test_readme.py's EXPECTED: {unchecked}")
    stale = sorted(set(EXPECTED) - commands)
    assert not stale, f"EXPECTED holds commands no page documents: {stale}"


def test_the_checks_can_fail(tmp_path: Path):
    with pytest.raises(AssertionError):
        number_below(r"^max (\S+)", 1e-3)("max 0.002\n", tmp_path)
    with pytest.raises(AssertionError):
        number_below(r"^max (\S+)", 1e-3)("max inf\n", tmp_path)
    with pytest.raises(AssertionError):
        prints(r"^done$")("not done\n", tmp_path)
    with pytest.raises(AssertionError):
        writes("missing.toml")("", tmp_path)
    far = {"points": [{"x_mm": x + 0.3, "y_mm": x} for x in (10.0, 30.0, 90.0, 190.0)]}
    with pytest.raises(AssertionError):
        localizes_the_grid(0.2)(json.dumps(far), tmp_path)


# Every block starts fresh interpreters (CasADi, OpenCV, SciPy imports) and the simulate
# block runs the paper's full 20 s closed loop and draws its figures: 5-12 s each on a
# loaded machine, hence ``slow``. They still run in the default suite.
@pytest.mark.slow
@pytest.mark.parametrize("block", _params())
def test_documented_block_runs(block: list[str], fresh_copy: Path):
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(p for p in (str(ROOT), env.get("PYTHONPATH")) if p)
    env["MPLBACKEND"] = "Agg"
    env["COLUMNS"] = "80"  # the width of the text tables the checks read
    for command in block:
        done = subprocess.run(_argv(command), cwd=fresh_copy, env=env, capture_output=True,
                              text=True, timeout=900, check=False)
        assert done.returncode == _expected_status(command, done.stdout), (
            f"{command!r} exited with {done.returncode}:\n"
            f"{done.stdout[-2000:]}\n{done.stderr[-2000:]}")
        for check in EXPECTED[command]:
            try:
                check(done.stdout, fresh_copy)
            except AssertionError as error:
                raise AssertionError(f"{command!r}: {error}\n{done.stdout[-3000:]}") from None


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
