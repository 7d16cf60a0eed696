"""``wmr-opt run SPEC`` (the whole job) and ``wmr-opt report OUT`` (its page, from OUT)."""

from __future__ import annotations

import signal
import sys
import threading
from pathlib import Path

import click

from wmr_opt.commands.common import cli_errors, writable_dir
from wmr_opt.pipeline.registry import STAGE_NAMES
from wmr_opt.pipeline.spec import SCALES


@click.command("run")
@click.argument("spec_file", type=click.Path(dir_okay=False, path_type=Path))
@click.option("--out", "out_dir", type=click.Path(file_okay=False, path_type=Path),
              default=None, help="Output folder (default: reports/<run name>).")
@click.option("--scale", type=click.Choice(SCALES), default=None,
              help="Sizes of the studies: smoke (CI: about 1 min), default (at most 5 min "
                   "on 2 cores; about 1.5), full (larger: the spec's [run.full.*] tables). "
                   "Default: the spec's [run] scale.")
@click.option("--fresh", is_flag=True, help="Discard what OUT holds and compute everything.")
@click.option("--workers", type=click.IntRange(min=0), default=None,
              help="Worker processes of the studies (default: one per core; 0: this one).")
@click.option("--scheduler", default=None, envvar="DASK_SCHEDULER_ADDRESS",
              help="Run the studies on an existing Dask scheduler, tcp://HOST:PORT "
                   "(or $DASK_SCHEDULER_ADDRESS).")
@click.option("--dask-local", type=click.IntRange(min=1), default=None,
              help="Run the studies on a local Dask cluster of N workers on 127.0.0.1.")
@click.option("--only", "only", multiple=True,
              type=click.Choice(STAGE_NAMES),
              help="Compute only this stage (repeatable); the others keep what OUT holds.")
@click.option("--quiet", is_flag=True, help="No progress bars.")
def run_command(spec_file: Path, out_dir: Path | None, scale: str | None, fresh: bool,
                workers: int | None, scheduler: str | None, dask_local: int | None,
                only: tuple[str, ...], quiet: bool) -> None:
    """Plan, simulate, verify, tune, calibrate and deploy as SPEC_FILE says; write the report.

    Every stage that finished before with the same inputs is not computed again, and a
    study stage killed half-way resumes from its store. Prints the verdict of the run's
    checks, then the report's path last.

    Exit status, after the report is written: 0 every check passed; 2 bad input or an
    output folder that cannot be written; 4 the tuning's verification or a certification
    failed; 5 the deployment check failed (tuning and certification passed); 130
    interrupted (finished stages and study points are kept).
    """
    from wmr_opt.pipeline.runner import run_pipeline
    from wmr_opt.pipeline.spec import load_run_spec
    from wmr_opt.report.run_report import write_run_report
    from wmr_opt.report.run_verdict import run_verdict

    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, signal.default_int_handler)
    with cli_errors():
        spec = load_run_spec(spec_file, scale)
        out = out_dir if out_dir is not None else Path("reports") / spec.name
        writable_dir(out, "--out")
        click.echo(f"run {spec.name} (scale {spec.scale}) into {out}")
        try:
            outcome = run_pipeline(spec, out, fresh=fresh, workers=workers,
                                   show_progress=not quiet, only=only, echo=click.echo,
                                   scheduler=scheduler, dask_local=dask_local)
        except KeyboardInterrupt:
            click.echo("interrupted: finished stages and study points are kept; run again "
                       "to resume", err=True)
            sys.exit(130)
        page = write_run_report(out)
        ran = sum(1 for _, status, _ in outcome.stages if status == "ran")
        click.echo(f"{ran} stage(s) computed in {outcome.seconds:.1f} s")
        verdict = run_verdict(out)
        for check in verdict.checks:
            click.echo(check.line)
        click.echo(f"verdict: {verdict.headline}")
        click.echo(f"summary: {out / 'summary.md'}")
        click.echo(f"report: {page}")
    if verdict.exit_code:
        sys.exit(verdict.exit_code)


@click.command("report")
@click.argument("out_dir", type=click.Path(file_okay=False, path_type=Path))
def report_command(out_dir: Path) -> None:
    """Write OUT_DIR/index.html and summary.md from what OUT_DIR holds (never recomputes).

    Prints the run's verdict and the page's path; exit status 0 whatever the verdict (the
    run's own exit status gave it), 2 when OUT_DIR holds no run.
    """
    from wmr_opt.report.run_report import write_run_report
    from wmr_opt.report.run_verdict import run_verdict

    with cli_errors():
        page = write_run_report(out_dir)
        click.echo(f"verdict: {run_verdict(out_dir).headline}")
        click.echo(f"report: {page}")
