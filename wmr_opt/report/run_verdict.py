"""The verdict of a pipeline run: which of its checks passed, which failed.

A run has up to three checks, read from what its output folder holds (never recomputed):
the tuning's verification (``OUT/tune/result.json``), a certification by any study stage
whose spec asks for one (``OUT/<stage>/study/summary.json``, ``certification``), and the
deployment check (``OUT/deploy/result.json``). ``wmr-opt run`` exits with
:data:`EXIT_UNVERIFIED` (4) when the tuning or a certification failed, else with
:data:`EXIT_DEPLOY_FAILED` (5) when the deployment check failed; the page and
``summary.md`` open with the same verdict.
"""

from __future__ import annotations

import json
import logging
from dataclasses import dataclass, field
from pathlib import Path

from wmr_opt.report.run_layout import STAGES, read_result

logger = logging.getLogger(__name__)

#: Exit status of a run whose tuning verification or certification failed (as
#: ``wmr-opt study run``).
EXIT_UNVERIFIED = 4
#: Exit status of a run whose deployment check failed (tuning and certification passed).
EXIT_DEPLOY_FAILED = 5


@dataclass(frozen=True)
class Check:
    """One check of the run.

    Attributes
    ----------
    name : str
        ``"tuning"``, ``"certification (<stage>)"`` or ``"deployment check"``.
    passed : bool or None
        True passed, False failed, None not decided (skipped).
    line : str
        One line saying the outcome, as the command prints it.
    exit_code : int
        The exit status a failure of this check gives.
    """

    name: str
    passed: bool | None
    line: str
    exit_code: int


@dataclass(frozen=True)
class RunVerdict:
    """Every check of a run.

    Attributes
    ----------
    checks : list of Check
        In the order of the stages.
    """

    checks: list[Check] = field(default_factory=list)

    @property
    def failed(self) -> list[Check]:
        """The checks that failed."""
        return [c for c in self.checks if c.passed is False]

    @property
    def passed(self) -> bool:
        """True when no check failed (a skipped check is not a failure)."""
        return not self.failed

    @property
    def exit_code(self) -> int:
        """0 when every check passed; 4 tuning or certification failed; else 5."""
        codes = [c.exit_code for c in self.failed]
        return min(codes) if codes else 0

    @property
    def headline(self) -> str:
        """One line naming the checks: ``passed (every check: ...)`` or ``FAILED: ...``."""
        if not self.checks:
            return "no check of this run has finished yet"
        if self.failed:
            ok = [c.name for c in self.checks if c.passed]
            return (f"FAILED: {', '.join(c.name for c in self.failed)}"
                    + (f" (passed: {', '.join(ok)})" if ok else ""))
        skipped = [c.name for c in self.checks if c.passed is None]
        done = [c.name for c in self.checks if c.passed]
        if not done:
            return f"passed: no check failed (skipped: {', '.join(skipped)})"
        return (f"passed (every check: {', '.join(done)}"
                + (f"; skipped: {', '.join(skipped)})" if skipped else ")"))


def _certification(out: Path, stage: str) -> Check | None:
    """The certification of a study stage, when its spec asked for one."""
    rec = read_result(out, stage)
    if rec is None or rec.get("status") == "skipped":
        return None
    study_dir = (rec.get("data") or {}).get("study_dir")
    if not study_dir:
        return None
    summary = out / study_dir / "summary.json"
    try:
        cert = json.loads(summary.read_text()).get("certification")
    except (OSError, ValueError):
        return None
    if not cert:
        return None
    return Check(f"certification ({stage})", bool(cert.get("certified")),
                 f"certification ({stage}): {cert.get('verdict', '')}".rstrip(": "),
                 EXIT_UNVERIFIED)


def run_verdict(out: str | Path) -> RunVerdict:
    """The checks of the run in ``out``, from its stage records.

    Parameters
    ----------
    out : path
        A pipeline run's output folder.

    Returns
    -------
    RunVerdict
    """
    out = Path(out)
    checks: list[Check] = []
    for stage in STAGES:
        cert = _certification(out, stage)
        if cert is not None:
            checks.append(cert)
    tune = (read_result(out, "tune") or {}).get("data", {})
    if "verified" in tune:
        checks.append(Check(
            "tuning", bool(tune["verified"]),
            f"tuning: verified, {tune['tuned']}" if tune["verified"] else
            f"tuning: NOT verified (unverified candidate {tune.get('candidate')})",
            EXIT_UNVERIFIED))
    deploy = (read_result(out, "deploy") or {}).get("data", {})
    if "passed" in deploy:
        failed = [k for k, ok in deploy.get("checks", {}).items() if not ok]
        checks.append(Check(
            "deployment check", bool(deploy["passed"]),
            "deployment check: passed" if deploy["passed"] else
            f"deployment check: FAILED ({', '.join(failed)}; see the report's "
            "Deployment check section)",
            EXIT_DEPLOY_FAILED))
    elif "skipped" in deploy:
        checks.append(Check("deployment check", None,
                            f"deployment check: skipped ({deploy['skipped']})",
                            EXIT_DEPLOY_FAILED))
    return RunVerdict(checks)
