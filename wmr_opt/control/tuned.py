"""Tuned controller configs (``tuned.toml``): writing, hashing and strict reading.

A tuned config holds the controller's ``[controller]`` table, the nominal model
(``[nominal]``) and the uncertainty box (``[uncertainty]``) it was tuned and verified for,
the verification results and the provenance, and a SHA-256 ``hash`` over everything
else, so an edited or truncated file is refused. The tables are read with the same
declarations as a scenario's (:class:`~wmr_opt.control.smc.SMCConfig`,
:class:`~wmr_opt.model.params.RobotParams`, :class:`~wmr_opt.model.params.UncertaintyBox`).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from wmr_opt.config import Table, dump_toml, load_toml, read_table, table_values, write_text_atomic
from wmr_opt.control.smc import SMCConfig
from wmr_opt.errors import ConfigError
from wmr_opt.model.params import RobotParams, UncertaintyBox

_HEADER = ("Tuned controller config written by 'wmr-opt study run'.\n"
           "Read by 'wmr-opt simulate --controller' and the deployment code;\n"
           "the hash covers every other key: edit nothing by hand.")


@dataclass(frozen=True)
class TunedConfig:
    """A tuned controller config as read from ``tuned.toml``.

    Attributes
    ----------
    controller : SMCConfig
        The tuned gains and options (``d_max_Nm`` from the box).
    nominal : RobotParams
        The controller's model the gains were tuned for.
    uncertainty : UncertaintyBox
        The box the gains were verified against.
    document : dict
        The whole file (verification, provenance, hash).
    """

    controller: SMCConfig
    nominal: RobotParams
    uncertainty: UncertaintyBox
    document: dict[str, Any]

    @property
    def hash(self) -> str:
        """The config's content hash (SHA-256, hex)."""
        return str(self.document["hash"])

    @property
    def verified(self) -> bool:
        """Whether every verification stage ran and passed (``verification.passed``)."""
        ver = self.document.get("verification")
        return isinstance(ver, dict) and ver.get("passed") is True

    @property
    def verified_under(self) -> dict[str, Any]:
        """What the verification holds for (scenario hash, box, criteria, measurement)."""
        ver = self.document.get("verification")
        return dict(ver.get("verified_under", {})) if isinstance(ver, dict) else {}


def clean_for_toml(value: Any) -> Any:
    """Drop ``None`` (TOML has no null) and turn tuples into lists, recursively."""
    if isinstance(value, dict):
        return {k: clean_for_toml(v) for k, v in value.items() if v is not None}
    if isinstance(value, (list, tuple)):
        return [clean_for_toml(v) for v in value]
    return value


def content_hash(doc: dict[str, Any]) -> str:
    """SHA-256 of the canonical JSON of a tuned document without its ``hash`` key."""
    body = clean_for_toml({k: v for k, v in doc.items() if k != "hash"})
    return hashlib.sha256(json.dumps(body, sort_keys=True, allow_nan=True).encode()).hexdigest()


def tuned_document(controller: SMCConfig, nominal: RobotParams, box: UncertaintyBox,
                   verification: dict[str, Any], provenance: dict[str, Any]
                   ) -> dict[str, Any]:
    """The content of ``tuned.toml`` (without its hash).

    Parameters
    ----------
    controller : SMCConfig
        The tuned controller.
    nominal : RobotParams
        Its nominal model.
    box : UncertaintyBox
        The uncertainty box it was verified against.
    verification : dict
        Verification results (vertices, Monte Carlo).
    provenance : dict
        Where it comes from (study name, spec hash, code version); the creation time
        [unix s] is added.
    """
    return {
        "controller": table_values(controller),
        "nominal": table_values(nominal),
        "uncertainty": table_values(box),
        "verification": verification,
        "provenance": {**provenance, "created_unix_s": float(int(time.time()))},
    }


def write_tuned(path: str | Path, doc: dict[str, Any]) -> str:
    """Write ``tuned.toml`` atomically; returns its hash (SHA-256 of the content)."""
    doc = clean_for_toml(doc)
    digest = content_hash(doc)
    write_text_atomic(path, dump_toml({"hash": digest, **doc}, header=_HEADER))
    return digest


def load_tuned(path: str | Path, *, allow_unverified: bool = False) -> TunedConfig:
    """Read a tuned config, check its hash and its verification, and return it.

    Parameters
    ----------
    path : path
        ``tuned.toml`` (or a ``candidate.toml``).
    allow_unverified : bool
        Accept a config whose verification did not pass (or never ran); the caller must
        say so in its output.

    Raises
    ------
    ConfigError
        If a key is missing or malformed, the hash does not match the content (the file
        was edited or truncated), or the config is unverified and that was not allowed.
    """
    doc = load_toml(path, "tuned config")
    stored = doc.get("hash")
    if not isinstance(stored, str):
        raise ConfigError(f"{path}: hash: required key is missing (not a tuned config?)")
    if content_hash(doc) != stored:
        raise ConfigError(f"{path}: hash: does not match the content (the file was edited "
                          "or damaged)")
    try:
        box = read_table(UncertaintyBox, Table(doc.get("uncertainty"), "uncertainty"))
        nominal = read_table(RobotParams, Table(doc.get("nominal"), "nominal"))
        controller = read_table(SMCConfig, Table(doc.get("controller"), "controller"))
    except ConfigError as err:
        raise ConfigError(f"{path}: {err}") from None
    controller = dataclasses.replace(controller, d_max_Nm=box.d_max_Nm)
    tuned = TunedConfig(controller, nominal, box, doc)
    if not tuned.verified and not allow_unverified:
        reasons = (doc.get("verification") or {}).get("reasons") or ["no verification"]
        raise ConfigError(f"{path}: unverified tuned config ({'; '.join(reasons)}); pass "
                          "--unverified to use it anyway")
    return tuned


#: Keys of a loop's tables that decide it first, named first when loops differ.
_LOOP_KEY_ORDER = ("measurement.camera_rate_hz", "estimator.kind")


def toml_value(value: Any) -> str:
    """A value as a TOML file writes it (``30``, ``"ekf"``, ``true``, ``[0.5, 0.5]``)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return json.dumps(value)
    if isinstance(value, float):
        return f"{value:g}"
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(toml_value(v) for v in value) + "]"
    return str(value)


def table_differences(verified: dict[str, Any], run: dict[str, Any], prefix: str = ""
                      ) -> list[tuple[str, Any, Any]]:
    """Keys whose values differ between two (nested) tables, with dotted names.

    Parameters
    ----------
    verified, run : dict
        The tables the verification holds and the run's (a key missing on one side is
        ``None`` there).
    prefix : str
        Dotted name of the tables (e.g. ``"uncertainty"``).

    Returns
    -------
    list of tuple
        ``(dotted key, verified value, run value)``, in the tables' key order.
    """
    out: list[tuple[str, Any, Any]] = []
    for key in list(verified) + [k for k in run if k not in verified]:
        name = f"{prefix}.{key}" if prefix else str(key)
        a, b = verified.get(key), run.get(key)
        if isinstance(a, dict) and isinstance(b, dict):
            out.extend(table_differences(a, b, name))
        elif a != b:
            out.append((name, a, b))
    return out


def loop_differences(verified: dict[str, Any], run_tables: dict[str, Any] | None
                     ) -> list[tuple[str, Any, Any]]:
    """The keys of ``[measurement]`` and ``[estimator]`` on which two loops differ.

    Parameters
    ----------
    verified : dict
        The verification's loop (``verified_under.measurement``: ``model`` and, for the
        camera loop, ``tables``).
    run_tables : dict or None
        The run's ``{"measurement": {...}, "estimator": {...}}``; None for a loop without
        a camera whose other keys do not apply (HIL's encoder loop).

    Returns
    -------
    list of tuple
        ``(dotted key, verified value, run value)``, the deciding keys
        (``measurement.camera_rate_hz``, ``estimator.kind``) first.
    """
    tables = verified.get("tables") or {}
    if run_tables is None or not tables:
        rate = (tables.get("measurement") or {}).get("camera_rate_hz",
                                                     verified.get("camera_rate_hz", 0.0))
        run_rate = ((run_tables or {}).get("measurement") or {}).get("camera_rate_hz", 0.0)
        return [("measurement.camera_rate_hz", rate, run_rate)] if rate != run_rate else []
    diffs = table_differences(dict(tables), dict(run_tables))
    rank = {name: i for i, name in enumerate(_LOOP_KEY_ORDER)}
    return sorted(diffs, key=lambda d: rank.get(d[0], len(rank)))


def describe_differences(diffs: list[tuple[str, Any, Any]], run_name: str = "the scenario",
                         named: int = 2) -> str:
    """The first ``named`` differences with both values, and how many more there are.

    Returns
    -------
    str
        e.g. ``measurement.camera_rate_hz = 30 in the verification, 0 in the scenario;
        estimator.kind = "ekf" in the verification, "ideal" in the scenario (and 5 more:
        measurement.latency_s, ...)``.
    """
    def value(v: Any) -> str:
        return "unset" if v is None else toml_value(v)

    parts = [f"{name} = {value(a)} in the verification, {value(b)} in {run_name}"
             for name, a, b in diffs[:named]]
    text = "; ".join(parts)
    rest = [name for name, _, _ in diffs[named:]]
    if rest:
        text += f" (and {len(rest)} more: {', '.join(rest)})"
    return text

