"""The ``wmr-opt`` command: one sub-command per job.

Each sub-command parses its arguments, calls the library and prints. Errors derived
from :class:`wmr_opt.errors.WmrOptError` become one readable line on stderr and a
non-zero exit status (2 for invalid input), never a traceback.
"""

from __future__ import annotations

import logging
import sys

import click

from wmr_opt._version import __version__
from wmr_opt.commands.analyze import analyze_command
from wmr_opt.commands.calibrate import calibrate_command
from wmr_opt.commands.deploy import deploy_group
from wmr_opt.commands.localize import localize_command
from wmr_opt.commands.plan import plan_command
from wmr_opt.commands.run import report_command, run_command
from wmr_opt.commands.simulate import simulate_command
from wmr_opt.commands.study import study_group

logger = logging.getLogger(__name__)


class _OncePerMessage(logging.Filter):
    """Let each distinct warning (logger, level, text) through once per command.

    A library function called more than once on the same input (a plan timed for the
    reference and again for a figure, the same study point in several stages) would
    otherwise say the same warning again; debug and info records always pass.
    """

    def __init__(self) -> None:
        super().__init__()
        self._seen: set[tuple[str, int, str]] = set()

    def filter(self, record: logging.LogRecord) -> bool:  # noqa: D102 - logging.Filter
        if record.levelno < logging.WARNING:
            return True
        key = (record.name, record.levelno, record.getMessage())
        if key in self._seen:
            return False
        self._seen.add(key)
        return True


def configure_logging(verbose: int) -> None:
    """Log to stderr as :func:`logging.basicConfig` does, each warning said once.

    Like ``basicConfig``, it changes nothing where the root logger already has a handler
    (an application embedding the command, or pytest's log capture).

    Parameters
    ----------
    verbose : int
        0 warnings, 1 info, 2 or more debug.
    """
    handler = logging.StreamHandler()
    handler.setFormatter(logging.Formatter("%(levelname)s %(name)s: %(message)s"))
    handler.addFilter(_OncePerMessage())
    logging.basicConfig(level=logging.WARNING - 10 * min(verbose, 2), handlers=[handler])


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="wmr-opt")
@click.option("-v", "--verbose", count=True, help="More log output (-v info, -vv debug).")
def cli(verbose: int) -> None:
    """Plan, control, verify, localise and deploy a two-wheeled mobile robot."""
    configure_logging(verbose)


cli.add_command(run_command)
cli.add_command(report_command)
cli.add_command(simulate_command)
cli.add_command(plan_command)
cli.add_command(study_group)
cli.add_command(calibrate_command)
cli.add_command(localize_command)
cli.add_command(deploy_group)
cli.add_command(analyze_command)


def main(argv: list[str] | None = None) -> None:
    """Entry point of the ``wmr-opt`` console script."""
    cli.main(args=argv if argv is not None else sys.argv[1:], prog_name="wmr-opt")
