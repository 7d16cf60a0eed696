"""Helpers shared by the sub-commands: turning library errors into one line and an exit code."""

from __future__ import annotations

import errno
import json
import os
import sys
import tempfile
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import click
import numpy as np

from wmr_opt.errors import (
    ConfigError,
    GeometryError,
    NoPathError,
    OutputPathError,
    WmrOptError,
)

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

    An :class:`OSError` that names a file (an output folder under a regular file, a
    read-only file system, ...) becomes one line naming that path, with exit status 2.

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
        _report(err, as_json, extra)
    except OSError as err:
        if err.filename is None:
            raise
        _report(OutputPathError(f"cannot use {err.filename}: {err.strerror or err}"),
                as_json, None)


def _report(err: WmrOptError, as_json: bool,
            extra: Callable[[WmrOptError], dict] | None) -> None:
    """Print ``err`` as one line (or one JSON object) and exit with its status."""
    code = exit_code_for(err)
    if as_json:
        payload = {"type": type(err).__name__, "message": str(err)}
        if extra is not None:
            payload.update(extra(err))
        click.echo(json.dumps({"error": payload}))
    else:
        click.echo(f"wmr-opt: error: {err}", err=True)
    sys.exit(code)


def _why_not_writable(path: Path, err: OSError) -> str:
    """The reason, in words, that ``path`` could not be created or written."""
    for parent in [path, *path.parents]:
        if parent.exists() and not parent.is_dir():
            return f"{parent} is a file, not a folder"
    if err.errno in (errno.EROFS,):
        return "the file system is read-only"
    if err.errno in (errno.EACCES, errno.EPERM):
        return "permission denied"
    return err.strerror or str(err)


def writable_dir(path: Path, what: str) -> Path:
    """Create the folder ``path`` if needed and check that a file can be written in it.

    Called before any work, so a bad output path costs nothing.

    Parameters
    ----------
    path : Path
        The output folder.
    what : str
        What it is for, for the message (e.g. ``"--out"``).

    Returns
    -------
    Path
        ``path``.

    Raises
    ------
    OutputPathError
        One line naming the path and why it cannot be written (exit status 2).
    """
    try:
        path.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(prefix=".wmr-opt-write-test-", dir=path)
        os.close(fd)
        os.unlink(probe)
    except OSError as err:
        raise OutputPathError(f"{what}: cannot write into {path}: "
                              f"{_why_not_writable(path, err)}") from err
    return path


def writable_file(path: Path, what: str) -> Path:
    """Check that the file ``path`` can be written (its folder is created if needed).

    Parameters
    ----------
    path : Path
        The output file.
    what : str
        What it is for, for the message (e.g. ``"--plot"``).

    Returns
    -------
    Path
        ``path``.

    Raises
    ------
    OutputPathError
        The path is a folder, or its folder cannot be written (exit status 2).
    """
    if path.is_dir():
        raise OutputPathError(f"{what}: {path} is a folder; give a file name")
    parent = path.parent if str(path.parent) else Path(".")
    try:
        writable_dir(parent, what)
    except OutputPathError as err:
        raise OutputPathError(f"{what}: cannot write {path}: "
                              f"{_why_not_writable(parent, err.__cause__)}") from err
    return path


def read_table(path: Path, columns: str, what: str, finite: bool = True) -> np.ndarray:
    """A whitespace-separated numeric table with the named ``columns`` (e.g. ``"Xf Yf"``).

    ``#`` starts a comment; blank lines are skipped. Errors name the file's line by its
    number as an editor shows it (the first line is line 1).

    Parameters
    ----------
    path : Path
        The file.
    columns : str
        The column names, separated by spaces (their count is the expected width).
    what : str
        What the file is, for the message (e.g. ``"pixels file"``).
    finite : bool
        Refuse NaN and infinite values.

    Returns
    -------
    numpy.ndarray
        Shape ``(rows, len(columns.split()))``.

    Raises
    ------
    ConfigError
        Missing or unreadable file, a line with another number of columns, a value that
        is not a number, no rows, or (with ``finite``) a non-finite value.
    """
    names = columns.split()
    try:
        text = path.read_text()
    except FileNotFoundError as err:
        raise ConfigError(f"{what} {path} does not exist") from err
    except (OSError, UnicodeDecodeError) as err:
        raise ConfigError(f"{what} {path}: cannot be read as text: {err}") from err
    rows = []
    for number, line in enumerate(text.splitlines(), 1):
        fields = line.split("#", 1)[0].split()
        if not fields:
            continue
        if len(fields) != len(names):
            raise ConfigError(f"{what} {path}, line {number}: expected {len(names)} "
                              f"columns ({columns}), got {len(fields)}")
        values = []
        for name, field in zip(names, fields, strict=True):
            try:
                values.append(float(field))
            except ValueError:
                raise ConfigError(f"{what} {path}, line {number}: column {name} is "
                                  f"{field!r}, expected a number") from None
        if finite and not all(np.isfinite(values)):
            raise ConfigError(f"{what} {path}, line {number}: expected finite numbers, "
                              f"got {' '.join(fields)}")
        rows.append(values)
    if not rows:
        raise ConfigError(f"{what} {path}: no rows (expected lines of {columns})")
    return np.array(rows, dtype=float)


def tuned_scenario(scenario: Any, controller_file: Path | None, unverified: bool,
                   other_loop: bool, hil: bool = False) -> tuple[Any, str | None]:
    """The scenario with a tuned controller, and the warning every output must carry.

    Parameters
    ----------
    scenario : Scenario
        The scenario.
    controller_file : Path or None
        A tuned config (``tuned.toml``); None leaves the scenario as it is.
    unverified, other_loop : bool
        Accept an unverified config / one verified in another loop or under another
        uncertainty box (``--other-loop``, alias ``--other-box``).
    hil : bool
        The run is ``deploy hil``'s: its loop is the encoders', not the scenario's camera.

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
                                     allow_other_box=other_loop,
                                     loop="encoders" if hil else "scenario")
    if not (unverified or other_loop):
        return scenario, None
    flags = " and ".join(w for w, on in (("--unverified", unverified),
                                         ("--other-loop", other_loop)) if on)
    warning = f"controller {controller_file} used with {flags}"
    click.echo(f"warning: {warning}", err=True)
    return scenario, warning
