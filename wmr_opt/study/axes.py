"""Scenario axes of a sweep: any scenario key (or several moving together) as a grid axis.

In ``[sweep]``, a quoted dotted key ``"table.key" = [v1, v2, ...]`` is a *single* axis over
the scenario key ``[table] key`` (``table`` is any table of
:data:`wmr_opt.sim.scenario.TABLES` or ``reference``; ``reference.timing.*`` keys have three
parts). A *combined* axis moves several keys together, one setting per value::

    [sweep.axes.estimator]
    values = [{"estimator.kind" = "differentiate"}, {"estimator.kind" = "ekf"},
              {"estimator.kind" = "ekf", "estimator.predict" = true}]
    labels = ["differentiate", "ekf", "ekf + predict"]   # optional

Each setting is applied to the scenario as if written in its ``[scenario.<table>]``
table, and every value is checked up front by building the scenario with it, so a bad
value is a :class:`~wmr_opt.errors.ConfigError` naming the sweep key, the index and what
the scenario table expected. The grid's *conditions* are the Cartesian product of the
axes; each condition carries the scenario tables that differ from the study's scenario
(as resolved), which is what a worker applies (:func:`condition_scenario`).
"""

from __future__ import annotations

import copy
import itertools
import json
from collections.abc import Callable
from typing import Any

from wmr_opt.config import key_fields, toml_value
from wmr_opt.errors import ConfigError
from wmr_opt.planning.timing import PlanTiming
from wmr_opt.planning.topp import TimingLimits
from wmr_opt.sim.references import REFERENCE_KINDS
from wmr_opt.sim.scenario import TABLES

#: The gain keys a sweep sets on the controller itself (a scenario axis may not set them).
GAIN_KEYS = ("gamma", "gamma1", "gamma2", "rho", "eta", "eta1", "eta2", "boundary_layer",
             "wheel_torque_limit_Nm")

#: The sub-table of ``[sweep]`` holding the combined axes.
AXES_TABLE = "axes"

#: Builds and validates a scenario from a (raw) scenario dict; returns its resolved dict.
Resolver = Callable[[dict[str, Any]], dict[str, Any]]


def scenario_tables() -> list[str]:
    """The scenario tables a sweep key may name: :data:`TABLES` and ``reference``."""
    return [*TABLES, "reference"]


def key_unit(dotted: str) -> str:
    """The unit of a scenario key (``""`` when dimensionless or not declared).

    Parameters
    ----------
    dotted : str
        ``"table.key"`` (e.g. ``"simulation.step_s"`` -> ``"s"``).
    """
    table, _, name = dotted.partition(".")
    classes = [TABLES[table]] if table in TABLES else list(REFERENCE_KINDS.values())
    if table == "reference" and name.startswith("timing."):
        classes, name = [PlanTiming, TimingLimits], name[len("timing."):]
    for cls in classes:
        for field_name, spec, _d, _r in key_fields(cls):
            if field_name == name:
                return spec.unit
    return ""


def _nest(dotted: str, value: object) -> dict[str, Any]:
    out: dict[str, Any] = {}
    node = out
    parts = dotted.split(".")
    for part in parts[:-1]:
        node = node.setdefault(part, {})
    node[parts[-1]] = copy.deepcopy(value)
    return out


def merge(base: dict[str, Any], over: dict[str, Any]) -> dict[str, Any]:
    """``base`` with the (nested) tables of ``over`` merged in, key by key (a copy)."""
    out = copy.deepcopy(base)
    for name, value in over.items():
        if isinstance(value, dict) and isinstance(out.get(name), dict):
            out[name] = merge(out[name], value)
        else:
            out[name] = copy.deepcopy(value)
    return out


def setting_override(setting: dict[str, Any]) -> dict[str, Any]:
    """A setting (dotted key -> value) as nested scenario tables."""
    out: dict[str, Any] = {}
    for dotted, value in setting.items():
        out = merge(out, _nest(dotted, value))
    return out


def _flatten(data: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    """``{"a": {"b": 1}, "c.d": 2}`` -> ``{"a.b": 1, "c.d": 2}`` (TOML dotted or quoted)."""
    out: dict[str, Any] = {}
    for name, value in data.items():
        full = f"{prefix}.{name}" if prefix else name
        if isinstance(value, dict):
            out.update(_flatten(value, full))
        else:
            out[full] = value
    return out


def _check_key(dotted: str, where: str) -> None:
    table, dot, name = dotted.partition(".")
    if not dot or not name:
        raise ConfigError(f"{where}: expected a scenario key \"table.key\" (e.g. "
                          f"\"simulation.step_s\"), got {dotted!r}")
    if table not in scenario_tables():
        raise ConfigError(f"{where}: unknown scenario table {table!r} (expected one of "
                          f"{', '.join(scenario_tables())})")
    if table == "controller" and name in GAIN_KEYS:
        raise ConfigError(f"{where}: controller.{name} is a gain the sweep sets itself; "
                          f"use the gain axis sweep.{name} instead")


def _label(value: object) -> str:
    return value if isinstance(value, str) else toml_value(value)


def _validated(resolve: Resolver, base: dict[str, Any], setting: dict[str, Any],
               where: str, name_key: bool = False) -> dict[str, Any]:
    """The resolved scenario with ``setting`` applied; errors name ``where``.

    An error about one of the setting's keys drops that key's name from the scenario's
    message (``where`` names it), or quotes it after ``where`` when ``name_key``.
    """
    try:
        return resolve(merge(base, setting_override(setting)))
    except ConfigError as err:
        text = str(err)
        for dotted in setting:  # "measurement.latency_s: expected ..." -> "expected ..."
            if text.startswith(f"{dotted}: "):
                text = text[len(dotted) + 2:]
                if name_key:
                    where = f'{where}."{dotted}"'
                break
        raise ConfigError(f"{where}: {text}") from None


def _single_axis(dotted: str, raw: object, resolve: Resolver, base: dict[str, Any]
                 ) -> dict[str, Any]:
    if "." not in dotted:  # a typo of a gain, most likely
        raise ConfigError(f"sweep.{dotted}: unknown key (known keys here: "
                          f"{', '.join(GAIN_KEYS)}, {AXES_TABLE}, or a scenario key "
                          "\"table.key\")")
    where = f'sweep."{dotted}"'
    _check_key(dotted, where)
    if not isinstance(raw, list) or not raw:
        raise ConfigError(f"{where}: expected a non-empty list of values of scenario key "
                          f"{dotted}, got {raw!r}")
    labels, built = [], []
    for j, value in enumerate(raw):
        built.append(_validated(resolve, base, {dotted: value}, f"{where}[{j}]"))
        labels.append(_label(value))
        if labels[-1] in labels[:-1]:
            raise ConfigError(f"{where}[{j}]: {labels[-1]} is already value "
                              f"[{labels.index(labels[-1])}]")
    return {"keys": [dotted], "unit": key_unit(dotted), "values": list(raw),
            "labels": labels, "settings": [{dotted: v} for v in raw], "built": built}


def _combined_axis(name: str, raw: object, resolve: Resolver, base: dict[str, Any]
                   ) -> dict[str, Any]:
    where = f"sweep.{AXES_TABLE}.{name}"
    if not isinstance(raw, dict):
        raise ConfigError(f"{where}: expected a table with values = [{{...}}, ...]")
    unknown = sorted(set(raw) - {"values", "labels"})
    if unknown:
        raise ConfigError(f"{where}.{unknown[0]}: unknown key (known keys here: labels, "
                          "values)")
    values = raw.get("values")
    if not isinstance(values, list) or not values or not all(
            isinstance(v, dict) and v for v in values):
        raise ConfigError(f"{where}.values: expected a non-empty list of tables of scenario "
                          f"keys (e.g. {{\"estimator.kind\" = \"ekf\"}}), got {values!r}")
    settings, keys, built = [], [], []
    for j, value in enumerate(values):
        setting = _flatten(value)
        for dotted in setting:
            _check_key(dotted, f"{where}.values[{j}].\"{dotted}\"")
            if dotted not in keys:
                keys.append(dotted)
        built.append(_validated(resolve, base, setting, f"{where}.values[{j}]",
                                name_key=True))
        settings.append(setting)
    labels = raw.get("labels", [", ".join(f"{k}={_label(v)}" for k, v in s.items())
                                for s in settings])
    if not isinstance(labels, list) or len(labels) != len(settings) or not all(
            isinstance(s, str) for s in labels) or len(set(labels)) != len(labels):
        raise ConfigError(f"{where}.labels: expected {len(settings)} distinct strings (one "
                          f"per value), got {labels!r}")
    return {"keys": keys, "unit": "", "labels": list(labels), "settings": settings,
            "built": built}


def resolved_axes(axes: dict[str, dict[str, Any]]) -> dict[str, dict[str, Any]]:
    """The axes as stored in the resolved spec (TOML-ready: no list of tables).

    A single axis keeps its ``values``; a combined axis its settings by label.
    """
    out = {}
    for name, axis in axes.items():
        entry = {"keys": axis["keys"], "unit": axis["unit"], "labels": axis["labels"]}
        if "values" in axis:
            entry["values"] = axis["values"]
        else:
            entry["settings"] = dict(zip(axis["labels"], axis["settings"], strict=True))
        out[name] = entry
    return out


def read_axes(sweep: dict[str, Any], resolve: Resolver, base: dict[str, Any]
              ) -> dict[str, dict[str, Any]]:
    """The scenario axes of a ``[sweep]`` table (its keys other than the gains).

    Parameters
    ----------
    sweep : dict
        The ``[sweep]`` table as parsed; the gain keys (:data:`GAIN_KEYS`) are ignored here.
    resolve : callable
        Builds a scenario from a raw scenario dict (raising :class:`ConfigError`) and
        returns its resolved dict.
    base : dict
        The study's raw scenario dict (file merged with ``[scenario.*]``).

    Returns
    -------
    dict
        Axis name (the dotted key, or the combined axis's name) -> ``keys``, ``unit``,
        ``labels`` (one per setting, in order), ``settings`` (dotted key -> value each),
        ``built`` (the resolved scenario of each setting) and, for a single axis,
        ``values``.
    """
    axes: dict[str, dict[str, Any]] = {}
    scenario_keys = {k: v for k, v in sweep.items() if k not in GAIN_KEYS and k != AXES_TABLE}
    for dotted, raw in _flatten_axes(scenario_keys).items():
        axes[dotted] = _single_axis(dotted, raw, resolve, base)
    combined = sweep.get(AXES_TABLE, {})
    if not isinstance(combined, dict):
        raise ConfigError(f"sweep.{AXES_TABLE}: expected tables [sweep.{AXES_TABLE}.NAME]")
    for name, raw in combined.items():
        if name in axes:
            raise ConfigError(f"sweep.{AXES_TABLE}.{name}: an axis of this name exists")
        axes[name] = _combined_axis(name, raw, resolve, base)
    _check_overlap(axes)
    return axes


def _flatten_axes(data: dict[str, Any]) -> dict[str, Any]:
    """Quoted (``"a.b" = [...]``) and dotted (``a.b = [...]``) keys alike, as dotted keys."""
    out: dict[str, Any] = {}
    for name, value in data.items():
        if isinstance(value, dict):
            out.update({f"{name}.{k}": v for k, v in _flatten(value).items()})
        else:
            out[name] = value
    return out


def _check_overlap(axes: dict[str, dict[str, Any]]) -> None:
    owner: dict[str, str] = {}
    for name, axis in axes.items():
        for dotted in axis["keys"]:
            if dotted in owner:
                raise ConfigError(f"sweep: scenario key {dotted} is moved by two axes "
                                  f"({owner[dotted]} and {name}); combine them in one "
                                  f"[sweep.{AXES_TABLE}.NAME]")
            owner[dotted] = name


def conditions(axes: dict[str, dict[str, Any]], resolve: Resolver, base: dict[str, Any],
               base_resolved: dict[str, Any]) -> list[dict[str, Any]]:
    """The grid's conditions: the Cartesian product of the axes' settings, in order.

    Each condition is ``{"conditions": {axis: label}, "scenario": {table: resolved
    table}}`` where ``scenario`` holds every table whose resolved value differs from the
    study's scenario (``base_resolved``). With more than one axis each combination is
    built once here (a combination can be invalid where each setting alone is not); a
    single axis's settings were built when it was read (``built``).
    """
    if not axes:
        return []
    out = []
    names = list(axes)
    for combo in itertools.product(*(range(len(axes[n]["settings"])) for n in names)):
        setting: dict[str, Any] = {}
        for n, j in zip(names, combo, strict=True):
            setting.update(axes[n]["settings"][j])
        labels = {n: axes[n]["labels"][j] for n, j in zip(names, combo, strict=True)}
        where = "sweep: conditions " + ", ".join(f"{n} = {v}" for n, v in labels.items())
        resolved = axes[names[0]]["built"][combo[0]] if len(names) == 1 else \
            _validated(resolve, base, setting, where)
        diff = {t: v for t, v in resolved.items() if base_resolved.get(t) != v}
        out.append({"conditions": labels, "scenario": diff})
    return out


def condition_key(override: dict[str, Any] | None) -> str:
    """A canonical text of a point's scenario override (``""`` for none)."""
    return json.dumps(override, sort_keys=True, separators=(",", ":")) if override else ""


def condition_scenario(base_resolved: dict[str, Any], override: dict[str, Any] | None
                       ) -> dict[str, Any]:
    """The resolved scenario dict of a point: the study's, with whole tables replaced."""
    if not override:
        return base_resolved
    return {**base_resolved, **override}
