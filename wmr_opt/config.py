"""Config keys declared once, and strict reading of TOML tables.

A config table is a frozen dataclass whose fields are :func:`key` s: each carries its
type, unit, bounds and help text. From that one declaration come the strict reader
(:func:`read_table`), the checks of values built in Python (:func:`check_fields`), the
resolved dump written next to outputs (:func:`table_values`) and the documentation rows
(:func:`key_rows`, the README's key table).

A :class:`Table` wraps one TOML table with its dotted path (``controller``,
``reference``...). Each accessor takes the key, the default and the constraint, and
raises :class:`~wmr_opt.errors.ConfigError` with ``"<path>.<key>: expected ..., got ..."``
when the value does not fit. :meth:`Table.finish` rejects keys nobody asked for, so a
typo never passes silently.
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Sequence
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any, TypeVar

from wmr_opt.errors import ConfigError

_MISSING = object()
T = TypeVar("T")


def load_toml(path: str | Path, what: str = "file") -> dict[str, Any]:
    """Read a TOML file; a missing file or a syntax error is a :class:`ConfigError`.

    Parameters
    ----------
    path : path
        The file.
    what : str
        What the file is, for the message (``"calibration file"``, ``"camera file"``...).
    """
    p = Path(path)
    try:
        with p.open("rb") as fh:
            return tomllib.load(fh)
    except FileNotFoundError:
        raise ConfigError(f"{what} {p} does not exist") from None
    except IsADirectoryError:
        raise ConfigError(f"{what} {p} is a folder, expected a TOML file") from None
    except tomllib.TOMLDecodeError as err:
        raise ConfigError(f"{what} {p}: not valid TOML ({err})") from None


def _is_number(value: object) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


class Table:
    """One TOML table being read.

    Parameters
    ----------
    data : dict
        The table's content (``{}`` when the table is absent).
    path : str
        Its dotted name, used in error messages.
    """

    def __init__(self, data: object, path: str) -> None:
        if data is None:
            data = {}
        if not isinstance(data, dict):
            raise ConfigError(f"{path}: expected a table, got {type(data).__name__}")
        self.data = data
        self.path = path
        self._used: set[str] = set()

    def _name(self, key: str) -> str:
        return f"{self.path}.{key}" if self.path else key

    def has(self, key: str) -> bool:
        """Whether ``key`` is present."""
        return key in self.data

    def raw(self, key: str, default: object = _MISSING) -> object:
        """The value as read, marking the key as known."""
        self._used.add(key)
        if key in self.data:
            return self.data[key]
        if default is _MISSING:
            raise ConfigError(f"{self._name(key)}: required key is missing")
        return default

    def table(self, key: str) -> Table:
        """A sub-table (empty when absent)."""
        return Table(self.raw(key, {}), self._name(key))

    def number(self, key: str, default: float | object = _MISSING, *, unit: str = "",
               minimum: float | None = None, exclusive: bool = False,
               maximum: float | None = None, maximum_exclusive: bool = False,
               finite: bool = True) -> float:
        """A finite number, optionally bounded below (``> minimum`` if ``exclusive``).

        With ``finite=False`` NaN and the infinities are numbers too (a diagnostic that
        does not exist, an infinite condition number).
        """
        value = self.raw(key, default)
        what = ("a finite number" if finite else "a number") + (f" [{unit}]" if unit else "")
        if minimum is not None and maximum is not None:
            what += (f" in {'(' if exclusive else '['}{minimum:g}, {maximum:g}"
                     f"{')' if maximum_exclusive else ']'}")
        elif minimum is not None:
            what += f" {'>' if exclusive else '>='} {minimum:g}"
        elif maximum is not None:
            what += f" {'<' if maximum_exclusive else '<='} {maximum:g}"
        if not _is_number(value) or (finite and not math.isfinite(float(value))):  # type: ignore[arg-type]
            raise ConfigError(f"{self._name(key)}: expected {what}, got {value!r}")
        x = float(value)  # type: ignore[arg-type]
        if minimum is not None and (x < minimum or (exclusive and x == minimum)):
            raise ConfigError(f"{self._name(key)}: expected {what}, got {value!r}")
        if maximum is not None and (x > maximum or (maximum_exclusive and x == maximum)):
            raise ConfigError(f"{self._name(key)}: expected {what}, got {value!r}")
        return x

    def integer(self, key: str, default: int | object = _MISSING, *,
                minimum: int | None = None, maximum: int | None = None,
                unit: str = "") -> int:
        """An integer, optionally bounded (``minimum <= value <= maximum``)."""
        value = self.raw(key, default)
        if isinstance(value, bool) or not isinstance(value, int) or \
                (minimum is not None and value < minimum) or \
                (maximum is not None and value > maximum):
            bound = (f" in [{minimum}, {maximum}]" if minimum is not None and maximum is not None
                     else f" >= {minimum}" if minimum is not None
                     else f" <= {maximum}" if maximum is not None else "")
            what = f"an integer{' [' + unit + ']' if unit else ''}{bound}"
            raise ConfigError(f"{self._name(key)}: expected {what}, got {value!r}")
        return int(value)

    def boolean(self, key: str, default: bool | object = _MISSING) -> bool:
        """A boolean."""
        value = self.raw(key, default)
        if not isinstance(value, bool):
            raise ConfigError(f"{self._name(key)}: expected true or false, got {value!r}")
        return value

    def string(self, key: str, default: str | object = _MISSING,
               choices: Sequence[str] | None = None, *, unit: str = "") -> str:
        """A string, optionally one of ``choices``; ``unit`` says what it is (``"path"``)."""
        value = self.raw(key, default)
        if not isinstance(value, str) or (choices is not None and value not in choices):
            expected = (f"one of {', '.join(repr(c) for c in choices)}" if choices else
                        "a string" + (f" [{unit}]" if unit else ""))
            raise ConfigError(f"{self._name(key)}: expected {expected}, got {value!r}")
        return value

    def vector(self, key: str, length: int, default: object = _MISSING, *, unit: str = "",
               minimum: float | None = None, exclusive: bool = False,
               scalar_ok: bool = False) -> tuple[float, ...]:
        """A list of ``length`` finite numbers (a single number if ``scalar_ok``)."""
        value = self.raw(key, default)
        if scalar_ok and _is_number(value):
            value = [value] * length
        bound = ""
        if minimum is not None:
            bound = f", each {'>' if exclusive else '>='} {minimum:g}"
        what = f"a list of {length} finite numbers" + (f" [{unit}]" if unit else "") + bound
        if scalar_ok:
            what = "a number or " + what
        if not isinstance(value, (list, tuple)) or len(value) != length or not all(
                _is_number(v) and math.isfinite(float(v)) for v in value):
            raise ConfigError(f"{self._name(key)}: expected {what}, got {value!r}")
        out = tuple(float(v) for v in value)
        if minimum is not None and any(v < minimum or (exclusive and v == minimum)
                                       for v in out):
            raise ConfigError(f"{self._name(key)}: expected {what}, got {value!r}")
        return out

    def points(self, key: str, default: object = _MISSING, *, unit: str = "m",
               min_count: int = 1) -> list[tuple[float, float]]:
        """A list of ``[x, y]`` pairs of finite numbers."""
        value = self.raw(key, default)
        what = f"a list of at least {min_count} [x, y] pairs of finite numbers [{unit}]"
        if not isinstance(value, (list, tuple)) or len(value) < min_count:
            raise ConfigError(f"{self._name(key)}: expected {what}, got {value!r}")
        out = []
        for j, pt in enumerate(value):
            if not isinstance(pt, (list, tuple)) or len(pt) != 2 or not all(
                    _is_number(v) and math.isfinite(float(v)) for v in pt):
                raise ConfigError(f"{self._name(key)}[{j}]: expected [x, y] finite numbers "
                                  f"[{unit}], got {pt!r}")
            out.append((float(pt[0]), float(pt[1])))
        return out

    def polygons(self, key: str, default: object = _MISSING, *, unit: str = "m",
                 min_count: int = 3) -> list[list[tuple[float, float]]]:
        """A list (maybe empty) of polygons, each a list of ``[x, y]`` pairs."""
        value = self.raw(key, default)
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"{self._name(key)}: expected a list of polygons (each a list "
                              f"of at least {min_count} [x, y] pairs [{unit}]), got {value!r}")
        sub = Table({f"{key}[{i}]": poly for i, poly in enumerate(value)}, self.path)
        return [sub.points(f"{key}[{i}]", unit=unit, min_count=min_count)
                for i in range(len(value))]

    def matrix(self, key: str, rows: int, columns: int, default: object = _MISSING, *,
               unit: str = "", finite: bool = True) -> tuple[tuple[float, ...], ...]:
        """A ``rows`` x ``columns`` matrix: a list of ``rows`` lists of finite numbers.

        ``rows = columns = 0`` takes a square matrix of any size (``[]`` too); with
        ``finite=False`` NaN and the infinities are numbers too.
        """
        value = self.raw(key, default)
        if hasattr(value, "tolist"):
            value = value.tolist()  # NumPy arrays
        size = rows or (len(value) if isinstance(value, (list, tuple)) else -1)
        width = columns or size
        if not isinstance(value, (list, tuple)) or len(value) != size or not all(
                isinstance(row, (list, tuple)) and len(row) == width
                and all(_is_number(v) and (not finite or math.isfinite(float(v)))
                        for v in row) for row in value):
            numbers = "finite numbers" if finite else "numbers"
            shape = (f"a {rows} x {columns} matrix (a list of {rows} lists of {columns} "
                     f"{numbers})" if rows else
                     f"a square matrix (a list of n lists of n {numbers})")
            raise ConfigError(f"{self._name(key)}: expected {shape}"
                              f"{' [' + unit + ']' if unit else ''}, got {value!r}")
        return tuple(tuple(float(v) for v in row) for row in value)

    def strings(self, key: str, default: object = _MISSING) -> tuple[str, ...]:
        """A list of strings."""
        value = self.raw(key, default)
        if not isinstance(value, (list, tuple)) or not all(isinstance(v, str) for v in value):
            raise ConfigError(f"{self._name(key)}: expected a list of strings, got {value!r}")
        return tuple(value)

    def grid(self, key: str, default: object = _MISSING, *, unit: str = "",
             minimum: float | None = None, exclusive: bool = False, length: int = 0,
             scalar_ok: bool = False) -> tuple[Any, ...]:
        """A non-empty list of candidate values (numbers, or lists of ``length`` numbers)."""
        value = self.raw(key, default)
        if not isinstance(value, (list, tuple)) or not value:
            raise ConfigError(f"{self._name(key)}: expected a non-empty list of candidate "
                              f"values{' [' + unit + ']' if unit else ''}, got {value!r}")
        sub = Table({f"{key}[{j}]": item for j, item in enumerate(value)}, self.path)
        if length:
            return tuple(sub.vector(f"{key}[{j}]", length, unit=unit, minimum=minimum,
                                    exclusive=exclusive, scalar_ok=scalar_ok)
                         for j in range(len(value)))
        return tuple(sub.number(f"{key}[{j}]", unit=unit, minimum=minimum, exclusive=exclusive)
                     for j in range(len(value)))

    def finish(self) -> None:
        """Raise if the table holds keys that were never read (typos, unknown options)."""
        unknown = sorted(set(self.data) - self._used)
        if unknown:
            known = ", ".join(sorted(self._used)) or "none"
            raise ConfigError(f"{self._name(unknown[0])}: unknown key (known keys here: "
                              f"{known})")


#: Marks a key without a default: it must be present.
REQUIRED = _MISSING

KINDS = ("number", "integer", "boolean", "string", "vector", "points", "number_or_choice",
         "polygons", "matrix", "grid", "strings")


@dataclass(frozen=True)
class KeySpec:
    """The declaration of one config key: its type, unit, bounds and help text.

    Attached to a dataclass field by :func:`key`; read by :func:`read_table`, checked by
    :func:`check_fields`, written by :func:`table_values` and documented by
    :func:`key_rows`.

    Attributes
    ----------
    kind : str
        One of :data:`KINDS`.
    unit : str
        Unit of the value (``"m"``, ``"N m"``...; ``""`` for dimensionless).
    help : str
        One line saying what the key is.
    minimum, maximum : float or None
        Bounds; ``exclusive`` / ``maximum_exclusive`` make them strict.
    length : int
        Number of elements of a ``"vector"`` key.
    scalar_ok : bool
        A ``"vector"`` key may be given as one number (repeated).
    choices : tuple of str or None
        Allowed values of a ``"string"`` key, or the words a ``"number_or_choice"`` key
        takes instead of a number.
    optional : bool
        The value may be absent (``None``; TOML has no null, so it is simply left out).
    min_count : int
        Least number of pairs of a ``"points"`` key, or of each polygon of a
        ``"polygons"`` key (a list of lists of ``[x, y]`` pairs).
    rows : int
        Number of rows of a ``"matrix"`` key (each a list of ``length`` numbers; 0 and 0:
        a square matrix of any size).
    finite : bool
        A ``"number"`` or ``"matrix"`` key must be finite (else NaN and the infinities
        are numbers too).

    A ``"grid"`` key is a non-empty list of candidate values: numbers, or lists of
    ``length`` numbers when ``length`` > 0 (one number standing for all when
    ``scalar_ok``); ``minimum`` bounds each number.
    """

    kind: str
    unit: str = ""
    help: str = ""
    minimum: float | None = None
    exclusive: bool = False
    maximum: float | None = None
    maximum_exclusive: bool = False
    length: int = 0
    scalar_ok: bool = False
    choices: tuple[str, ...] | None = None
    optional: bool = False
    min_count: int = 1
    rows: int = 0
    finite: bool = True


def key(default: object, kind: str, *, help: str, unit: str = "",  # noqa: A002
        minimum: float | None = None, exclusive: bool = False,
        maximum: float | None = None, maximum_exclusive: bool = False, length: int = 0,
        scalar_ok: bool = False, choices: Sequence[str] | None = None,
        optional: bool = False, min_count: int = 1, rows: int = 0,
        finite: bool = True) -> Any:
    """A dataclass field that is a config key (see :class:`KeySpec`).

    ``default`` may be :data:`REQUIRED`; an ``optional`` key defaults to ``None``.
    """
    if kind not in KINDS:
        raise ValueError(f"unknown key kind {kind!r}")
    spec = KeySpec(kind, unit, help, minimum, exclusive, maximum, maximum_exclusive, length,
                   scalar_ok, tuple(choices) if choices is not None else None, optional,
                   min_count, rows, finite)
    value = None if default is REQUIRED else default
    return field(default=value, metadata={"key": spec, "required": default is REQUIRED})


def key_fields(cls: type) -> list[tuple[str, KeySpec, object, bool]]:
    """``(name, spec, default, required)`` of every config key of a dataclass, in order."""
    out = []
    for f in fields(cls):
        spec = f.metadata.get("key")
        if spec is not None:
            out.append((f.name, spec, f.default, bool(f.metadata.get("required"))))
    return out


def _read_key(table: Table, name: str, spec: KeySpec, default: object) -> object:
    if spec.optional and table.raw(name, None) is None:
        return None
    if spec.kind == "number":
        return table.number(name, default, unit=spec.unit, minimum=spec.minimum,
                            exclusive=spec.exclusive, maximum=spec.maximum,
                            maximum_exclusive=spec.maximum_exclusive, finite=spec.finite)
    if spec.kind == "integer":
        return table.integer(name, default,
                             minimum=None if spec.minimum is None else int(spec.minimum),
                             maximum=None if spec.maximum is None else int(spec.maximum),
                             unit=spec.unit)
    if spec.kind == "boolean":
        return table.boolean(name, default)
    if spec.kind == "string":
        return table.string(name, default, spec.choices, unit=spec.unit)
    if spec.kind == "number_or_choice":
        if isinstance(table.raw(name, default), str):
            return table.string(name, default, spec.choices)
        if not _is_number(table.raw(name, default)):
            words = " or ".join(f'"{c}"' for c in spec.choices or ())
            raise ConfigError(f"{table._name(name)}: expected a number [{spec.unit}] or "
                              f"{words}, got {table.raw(name, default)!r}")
        return table.number(name, default, unit=spec.unit, minimum=spec.minimum,
                            exclusive=spec.exclusive, maximum=spec.maximum,
                            maximum_exclusive=spec.maximum_exclusive)
    if spec.kind == "vector":
        return table.vector(name, spec.length, default, unit=spec.unit, minimum=spec.minimum,
                            exclusive=spec.exclusive, scalar_ok=spec.scalar_ok)
    if spec.kind == "grid":
        return table.grid(name, default, unit=spec.unit, minimum=spec.minimum,
                          exclusive=spec.exclusive, length=spec.length,
                          scalar_ok=spec.scalar_ok)
    if spec.kind == "matrix":
        return table.matrix(name, spec.rows, spec.length, default, unit=spec.unit,
                            finite=spec.finite)
    if spec.kind == "strings":
        return table.strings(name, default)
    if spec.kind == "polygons":
        return tuple(tuple(poly) for poly in table.polygons(
            name, default, unit=spec.unit or "m", min_count=spec.min_count))
    return tuple(table.points(name, default, unit=spec.unit or "m",
                              min_count=spec.min_count))


def read_table(cls: type[T], table: Table, base: object | None = None) -> T:
    """Read a TOML table into the dataclass ``cls`` whose fields are :func:`key` s.

    Every key is checked against its declaration; unknown keys are errors. Defaults come
    from ``base`` (an instance of ``cls``) where given, else from the declaration.
    """
    values = {}
    for name, spec, default, required in key_fields(cls):
        if base is not None:
            default = getattr(base, name)
        elif required:
            default = _MISSING
        values[name] = _read_key(table, name, spec, default)
    table.finish()
    return cls(**values)


def check_fields(obj: object, path: str) -> None:
    """Validate and normalise (floats, tuples) the key fields of a frozen dataclass.

    Call from ``__post_init__``: values built in Python get the same checks and the same
    messages (``"<path>.<key>: expected ..."``) as values read from TOML.
    """
    for name, spec, _default, _required in key_fields(type(obj)):
        value = getattr(obj, name)
        if value is None and spec.optional:
            continue
        if hasattr(value, "tolist") and spec.kind in ("vector", "points", "matrix", "grid"):
            value = value.tolist()  # NumPy arrays
        if spec.kind == "points" and isinstance(value, tuple):
            value = [list(p) if isinstance(p, (list, tuple)) else p for p in value]
        if spec.kind == "polygons" and isinstance(value, (list, tuple)):
            value = [[list(p) if isinstance(p, (list, tuple)) else p for p in poly]
                     if isinstance(poly, (list, tuple)) else poly for poly in value]
        if spec.kind == "vector" and isinstance(value, tuple):
            value = list(value)
        if spec.kind in ("grid", "matrix", "strings") and isinstance(value, tuple):
            value = [list(v) if isinstance(v, tuple) else v for v in value]
        checked = _read_key(Table({name: value}, path), name, spec, _MISSING)
        object.__setattr__(obj, name, checked)


def _plain(value: object) -> object:
    if isinstance(value, tuple):
        return [_plain(v) for v in value]
    return value


def table_values(obj: object) -> dict[str, Any]:
    """The key fields of a config dataclass as TOML-ready values (``None`` left out)."""
    return {name: _plain(getattr(obj, name)) for name, _s, _d, _r in key_fields(type(obj))
            if getattr(obj, name) is not None}


def _default_text(spec: KeySpec, default: object, required: bool) -> str:
    if required:
        return "required"
    if default is None:
        return "none"
    return toml_value(_plain(default))


def key_rows(cls: type, prefix: str) -> list[tuple[str, str, str, str]]:
    """``(key, default, unit, help)`` rows documenting a config dataclass.

    ``prefix`` is the table's dotted path (``""`` for keys at the top of a file).
    """
    rows = []
    for name, spec, default, required in key_fields(cls):
        unit = spec.unit
        if spec.choices:
            words = " \\| ".join(f'"{c}"' for c in spec.choices)
            unit = f"{unit} \\| {words}" if spec.kind == "number_or_choice" else words
        rows.append((f"{prefix}.{name}" if prefix else name,
                     _default_text(spec, default, required), unit, spec.help))
    return rows


def key_rows_markdown(rows: Sequence[tuple[str, str, str, str]]) -> str:
    """A Markdown table of :func:`key_rows` rows (key, default, unit / choices, meaning)."""
    lines = ["| key | default | unit / choices | meaning |", "| --- | --- | --- | --- |"]
    for k, d, u, h in rows:
        lines.append(f"| `{k}` | {d} | {u} | {h.replace('|', chr(92) + '|')} |")
    return "\n".join(lines) + "\n"


def toml_value(value: object) -> str:
    """TOML literal of a bool, int, float (NumPy scalars too), str or (nested) list."""
    import numpy as np

    if isinstance(value, (bool, np.bool_)):
        return "true" if value else "false"
    if isinstance(value, (int, np.integer)):
        return str(int(value))
    if isinstance(value, (float, np.floating)):
        v = float(value)
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(value, str):
        escaped = value.replace("\\", "\\\\").replace('"', '\\"')
        return f'"{escaped}"'
    if isinstance(value, (list, tuple, np.ndarray)):
        return "[" + ", ".join(toml_value(v) for v in value) + "]"
    if isinstance(value, dict):  # an inline table (e.g. inside a list)
        return "{" + ", ".join(f"{_toml_key(k)} = {toml_value(v)}" for k, v in value.items()
                               if v is not None) + "}"
    raise TypeError(f"cannot write {type(value).__name__} to TOML")


def _toml_key(key: str) -> str:
    """A TOML key: bare when it is only ``A-Za-z0-9_-``, else quoted."""
    plain = key and key.isascii() and all(c.isalnum() or c in "_-" for c in key)
    return key if plain else toml_value(key)


def dump_toml(data: dict[str, Any], header: str = "") -> str:
    """Write a document of scalars, lists and (nested) tables as TOML text.

    ``None`` values are left out (TOML has no null).
    """
    lines = [f"# {line}" for line in header.splitlines()]

    def emit(table: dict[str, Any], prefix: str) -> None:
        for key, value in table.items():
            if not isinstance(value, dict) and value is not None:
                lines.append(f"{_toml_key(key)} = {toml_value(value)}")
        for key, value in table.items():
            if isinstance(value, dict):
                name = f"{prefix}.{_toml_key(key)}" if prefix else _toml_key(key)
                lines.append("")
                lines.append(f"[{name}]")
                emit(value, name)

    emit(data, "")
    return "\n".join(lines) + "\n"


def json_ready(value: Any) -> Any:
    """A value as strict JSON can hold it, recursively.

    NumPy arrays and scalars become lists and Python numbers, tuples become lists, and
    non-finite floats (NaN, infinity: "does not exist", e.g. never settled) become
    ``None`` (JSON null).
    """
    import numpy as np

    if isinstance(value, np.ndarray):
        value = value.tolist()
    elif isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: json_ready(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_ready(v) for v in value]
    return value


def merge_tables(base: dict[str, Any], over: dict[str, Any], *,
                 dotted_leaves: bool = False) -> dict[str, Any]:
    """``over`` merged into a copy of ``base``, table by table (neither is changed).

    Parameters
    ----------
    base, over : dict
        TOML documents or tables; a value of ``over`` replaces the one of ``base`` unless
        both are tables, which are merged the same way.
    dotted_leaves : bool
        Treat a key with a dot (``"montecarlo.samples"``, an override of another file's
        key) as a value even when it holds a table.

    Returns
    -------
    dict
    """
    import copy

    out = copy.deepcopy(base)
    for key, value in over.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict) and not (
                dotted_leaves and "." in key):
            out[key] = merge_tables(out[key], value, dotted_leaves=dotted_leaves)
        else:
            out[key] = copy.deepcopy(value)
    return out


def write_text_atomic(path: str | Path, text: str) -> None:
    """Write ``text`` to ``path`` through a temporary file and a rename (never truncated)."""
    import os
    import tempfile

    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=p.parent, prefix=f".{p.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w") as fh:
            fh.write(text)
        os.replace(tmp, p)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
