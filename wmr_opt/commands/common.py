"""Helpers shared by the sub-commands: turning library errors into one line and an exit code."""

from __future__ import annotations

import json
import sys
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import click
import numpy as np

from wmr_opt.errors import ConfigError, GeometryError, NoPathError, WmrOptError

#: Exit status for invalid input (bad config, bad geometry, bad data).
EXIT_INVALID = 2
#: Exit status for a well-formed request that has no solution (e.g. no path).
EXIT_NO_SOLUTION = 3


def exit_code_for(error: WmrOptError) -> int:
    """The exit status the CLI uses for ``error``."""
    if isinstance(error, NoPathError):
        return EXIT_NO_SOLUTION
    if isinstance(error, (ConfigError, GeometryError)):
        return EXIT_INVALID
    return EXIT_INVALID


@contextmanager
def cli_errors(as_json: bool = False,
               extra: Callable[[WmrOptError], dict] | None = None) -> Iterator[None]:
    """Turn a :class:`WmrOptError` raised inside the block into one line and an exit code.

    Parameters
    ----------
    as_json : bool
        Print ``{"error": {"type": ..., "message": ...}}`` on stdout instead of a line on
        stderr.
    extra : callable, optional
        Extra fields for the JSON error object.
    """
    try:
        yield
    except WmrOptError as err:
        code = exit_code_for(err)
        if as_json:
            payload = {"type": type(err).__name__, "message": str(err)}
            if extra is not None:
                payload.update(extra(err))
            click.echo(json.dumps({"error": payload}))
        else:
            click.echo(f"wmr-opt: error: {err}", err=True)
        sys.exit(code)


def read_table(path: Path, columns: str, what: str, finite: bool = True) -> np.ndarray:
    """A whitespace-separated numeric table with the named ``columns`` (e.g. ``"Xf Yf"``).

    Raises
    ------
    ConfigError
        Missing file, unreadable rows, wrong column count, or (with ``finite``)
        non-finite values.
    """
    n = len(columns.split())
    try:
        data = np.loadtxt(path, ndmin=2)
    except FileNotFoundError as err:
        raise ConfigError(f"{what} {path} does not exist") from err
    except ValueError as err:
        raise ConfigError(f"{what} {path}: {err}") from err
    if data.shape[1] != n:
        raise ConfigError(f"{what} {path}: expected {n} columns ({columns}), got "
                          f"{data.shape[1]}")
    if finite and not np.isfinite(data).all():
        raise ConfigError(f"{what} {path}: contains NaN or infinite values")
    return data


def tuned_scenario(scenario: Any, controller_file: Path | None, unverified: bool,
                   other_box: bool) -> tuple[Any, str | None]:
    """The scenario with a tuned controller, and the warning every output must carry.

    Parameters
    ----------
    scenario : Scenario
        The scenario.
    controller_file : Path or None
        A tuned config (``tuned.toml``); None leaves the scenario as it is.
    unverified, other_box : bool
        Accept an unverified config / one verified under another uncertainty box.

    Returns
    -------
    scenario : Scenario
        With the tuned controller, nominal model and box.
    warning : str or None
        Said on stderr here; the caller prints it in its own output too.
    """
    if controller_file is None:
        return scenario, None
    from wmr_opt.sim.scenario import with_tuned_controller

    scenario = with_tuned_controller(scenario, controller_file, allow_unverified=unverified,
                                     allow_other_box=other_box)
    if not (unverified or other_box):
        return scenario, None
    flags = " and ".join(w for w, on in (("--unverified", unverified),
                                         ("--other-box", other_box)) if on)
    warning = f"controller {controller_file} used with {flags}"
    click.echo(f"warning: {warning}", err=True)
    return scenario, warning
