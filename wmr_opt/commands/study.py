"""``wmr-opt study run|status|export|report``."""

from __future__ import annotations

import json
import signal
import sys
import threading
from pathlib import Path

import click

from wmr_opt.commands.common import cli_errors, writable_dir


def _finish(out_dir: Path, write_html: bool = True) -> dict:
    """Write ``summary.json``, ``tuned.toml`` (tune) and the HTML report from the store."""
    from wmr_opt.study.finish import finish
    from wmr_opt.study.runner import require_store

    with require_store(out_dir) as store, store.shared_reads():  # each result decoded once
        analysis = finish(out_dir, store)
        if write_html:
            from wmr_opt.report.study_report import write_report

            analysis["report"] = str(write_report(out_dir, analysis, store))
    return analysis


#: Exit status of a tuning study whose verification did not pass, or of a certification
#: that did not certify.
EXIT_UNVERIFIED = 4


def _say_tuned(analysis: dict, exit_on_failure: bool) -> None:
    """Name the tuned config written; for an unverified one, why, and exit 4 if asked."""
    if "tuned_file" not in analysis:
        return
    record = analysis["verification"]
    if record["passed"]:
        click.echo(f"tuned controller config: {analysis['tuned_file']} "
                   f"(verified; hash {analysis['tuned_hash'][:12]})")
        return
    click.echo(f"verification FAILED: best gains written only as {analysis['tuned_file']} "
               "(unverified; no tuned.toml)", err=True)
    for reason in record["reasons"]:
        click.echo(f"  - {reason}", err=True)
    if exit_on_failure:
        sys.exit(EXIT_UNVERIFIED)


def _say_certified(analysis: dict, exit_on_failure: bool) -> None:
    """A certification's verdict as the last line; exit 4 if not certified and asked."""
    record = analysis.get("certification")
    if record is None:
        return
    click.echo(record["verdict"])
    if not record["certified"] and exit_on_failure:
        sys.exit(EXIT_UNVERIFIED)


@click.group("study")
def study_group() -> None:
    """Parameter studies: sweeps, Monte Carlo, worst-case search, region, tuning."""


@study_group.command("run")
@click.argument("spec_file", type=click.Path(dir_okay=False, path_type=Path))
@click.option("--out", "out_dir", required=True, type=click.Path(file_okay=False,
                                                                  path_type=Path),
              help="Output folder (store.sqlite, summary.json, report/, tuned.toml).")
@click.option("--fresh", is_flag=True, help="Discard an existing store in OUT and start anew.")
@click.option("--workers", type=click.IntRange(min=0), default=None,
              help="Local worker processes (default: one per core; 0 = in this process).")
@click.option("--scheduler", default=None, envvar="DASK_SCHEDULER_ADDRESS",
              help="Run on an existing Dask scheduler, tcp://HOST:PORT "
                   "(or $DASK_SCHEDULER_ADDRESS).")
@click.option("--dask-local", type=click.IntRange(min=1), default=None,
              help="Start a local Dask cluster with N workers on 127.0.0.1 (no dashboard).")
@click.option("--no-report", is_flag=True, help="Skip the HTML report.")
@click.option("--quiet", is_flag=True, help="No progress bar.")
def run_command(spec_file: Path, out_dir: Path, fresh: bool, workers: int | None,
                scheduler: str | None, dask_local: int | None, no_report: bool,
                quiet: bool) -> None:
    """Run or resume SPEC_FILE into OUT; only points not yet done are computed.

    Exit status: 0 done; 130 interrupted (finished points are kept); 1 some points failed
    (they are retried on the next run); 2 bad input; 4 a tuning study whose verification
    did not pass (its best gains are written as candidate.toml, never as tuned.toml), or
    a certification (``[montecarlo] target_failure_probability``) that did not certify;
    its verdict is the last line.
    """
    from wmr_opt.study.runner import run_study
    from wmr_opt.study.spec import load_spec

    # A shell starts a background job with SIGINT ignored; a study must still stop cleanly
    # on Ctrl-C / kill -INT (finished points committed), so take SIGINT back.
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, signal.default_int_handler)
    with cli_errors():
        writable_dir(out_dir, "--out")
        spec = load_spec(spec_file)
        outcome = run_study(spec, out_dir, fresh=fresh, workers=workers, scheduler=scheduler,
                            dask_local=dask_local, show_progress=not quiet)
        st = outcome.status
        click.echo(f"{spec.name}: {st['done']} of {st['total']} points done, "
                   f"{st['failed']} failed, {st['pending']} pending "
                   f"({outcome.computed} computed this run in {outcome.wall_seconds:.1f} s"
                   f"{', ' + outcome.backend if outcome.backend else ''})")
        if outcome.interrupted:
            click.echo("interrupted: finished points are committed; run again to resume",
                       err=True)
            sys.exit(130)
        if outcome.failed:
            click.echo(f"{outcome.failed} point(s) failed (see 'wmr-opt study export'); "
                       "they are retried on the next run", err=True)
            sys.exit(1)
        if outcome.stopped_early:
            click.echo("stopped early: no outcome of the samples not run could certify "
                       "the target")
        if outcome.complete:
            analysis = _finish(out_dir, write_html=not no_report)
            if "report" in analysis:
                click.echo(f"report: {analysis['report']}")
            _say_tuned(analysis, exit_on_failure=True)
            _say_certified(analysis, exit_on_failure=True)


@study_group.command("status")
@click.argument("out_dir", type=click.Path(file_okay=False, path_type=Path))
@click.option("--json", "as_json", is_flag=True, help="Print a JSON object.")
def status_command(out_dir: Path, as_json: bool) -> None:
    """Point counts of the study in OUT_DIR."""
    from wmr_opt.study.runner import require_store
    from wmr_opt.study.stages import study_status

    with cli_errors(as_json):
        with require_store(out_dir) as store:
            study = store.spec().get("study", {})
            st = study_status(study.get("kind", ""), store)
            name = study.get("name", "?")
        summary = out_dir / "summary.json"
        if summary.is_file():  # a certification's verdict, from the last analysis
            cert = json.loads(summary.read_text()).get("certification")
            if cert:
                st["certification"] = cert
        if as_json:
            click.echo(json.dumps(st))
        else:
            later = st["stages_not_reached"]
            click.echo(
                f"{name}: total {st['total']}, done {st['done']}, failed {st['failed']}, "
                f"pending {st['pending']}"
                + (f" + {len(later)} stage(s) not reached ({', '.join(later)})" if later
                   else "")
                + ("" if st["complete"] else ": not complete"))
            if "certification" in st:
                click.echo(st["certification"]["verdict"])


@study_group.command("export")
@click.argument("out_dir", type=click.Path(file_okay=False, path_type=Path))
@click.option("--format", "fmt", type=click.Choice(["csv", "json", "parquet"]),
              default="csv", show_default=True)
@click.option("--output", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="Write to this file (default: standard output; required for parquet).")
def export_command(out_dir: Path, fmt: str, output: Path | None) -> None:
    """One row per (point, sample) with its metrics."""
    from wmr_opt.study.export import export
    from wmr_opt.study.runner import require_store

    with cli_errors():
        with require_store(out_dir) as store:
            text = export(store, fmt, output)
        if text is not None:
            click.echo(text, nl=False)


@study_group.command("report")
@click.argument("out_dir", type=click.Path(file_okay=False, path_type=Path))
def report_command(out_dir: Path) -> None:
    """(Re)write summary.json, the HTML report and (tune) tuned.toml from the store."""
    with cli_errors():
        analysis = _finish(out_dir)
        click.echo(f"report: {analysis['report']}")
        _say_tuned(analysis, exit_on_failure=False)
        _say_certified(analysis, exit_on_failure=False)
