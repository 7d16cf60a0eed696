"""Study specifications: ``studies/NAME.toml`` read strictly, resolved and hashed.

A spec names its scenario (``[study] scenario = "paper.toml"``, a path relative to the
spec, optionally overridden by ``[scenario.<table>]`` tables, or given inline), its kind
(``sweep``, ``montecarlo``, ``worstcase``, ``region``, ``tune``), the kind's parameters in
the table of the same name, and pass/fail ``[criteria]``. Unknown keys and bad values are
:class:`~wmr_opt.errors.ConfigError` naming the key. The resolved spec (every default
filled in) is what is hashed, stored with the results and shown in the report.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, field, make_dataclass
from pathlib import Path
from typing import Any

from wmr_opt.config import (
    REQUIRED,
    Table,
    key,
    key_fields,
    load_toml,
    merge_tables,
    read_table,
    table_values,
)
from wmr_opt.control.smc import SMCConfig
from wmr_opt.errors import ConfigError
from wmr_opt.sim.metrics import CRITERIA_METRICS, METRICS
from wmr_opt.sim.scenario import Scenario, scenario_from_dict
from wmr_opt.study import axes as scenario_axes
from wmr_opt.study.montecarlo import zero_failure_samples

KINDS = ("sweep", "montecarlo", "worstcase", "region", "tune")




@dataclass(frozen=True)
class StudyKeys:
    """The ``[study]`` table of a spec.

    Attributes
    ----------
    kind, name, scenario, description, points_per_task : see their ``help``
        Each field is a :func:`~wmr_opt.config.key`; its type, unit, default and
        meaning are in its declaration and in ``docs/file_keys.md``.
    """

    kind: str = key(REQUIRED, "string", choices=KINDS, help="what the study does")
    name: str | None = key(None, "string", optional=True,
                           help="study name (absent: the file's stem)")
    scenario: str | None = key(None, "string", unit="path of a scenario TOML file",
                               optional=True,
                               help="path of the scenario file, relative to the spec "
                                    "(absent: the scenario is given inline)")
    description: str = key("", "string", help="one line about the study")
    points_per_task: int = key(0, "integer", minimum=0,
                               help="points evaluated together in one task (0: automatic)")


def _gain_grid_keys() -> list[tuple[str, Any, Any]]:
    """The fields of :class:`SweepKeys`, from the controller's own declarations.

    Each gain of :data:`wmr_opt.study.axes.GAIN_KEYS` takes the unit, bound and meaning of
    its :class:`~wmr_opt.control.smc.SMCConfig` key; a pair gain (``gamma``, ``eta``) is
    swept as one value for both or, by ``<gain>1`` / ``<gain>2``, apart.
    """
    specs = {name: (spec, default) for name, spec, default, _r in key_fields(SMCConfig)}
    out: list[tuple[str, Any, Any]] = []
    for name in scenario_axes.GAIN_KEYS:
        if name[-1] in "12":
            continue
        spec, default = specs[name]
        bounds = {"unit": spec.unit, "minimum": spec.minimum, "exclusive": spec.exclusive}
        if name in ("gamma", "eta"):
            first = (float(default[0]),)
            out.append((name, tuple[float, ...], key(
                first, "grid", **bounds, help=f"candidates of both {spec.help}")))
            for i in (1, 2):
                out.append((f"{name}{i}", tuple[float, ...] | None, key(
                    None, "grid", **bounds, optional=True,
                    help=f"candidates of {name}{i} alone (with {name}{3 - i}, instead of "
                         f"{name}; absent: {list(first)})")))
        elif spec.kind == "vector":
            out.append((name, tuple[tuple[float, ...], ...], key(
                (tuple(default),), "grid", **bounds, length=spec.length,
                scalar_ok=spec.scalar_ok, help=f"candidates of the {spec.help}")))
        else:
            out.append((name, tuple[float, ...], key(
                (float(default),), "grid", **bounds, help=f"candidates of the {spec.help}")))
    return out


#: The gain grid of ``[sweep]`` (a ``tune`` study's too); its other keys are scenario axes.
SweepKeys = make_dataclass("SweepKeys", _gain_grid_keys(), frozen=True)
SweepKeys.__doc__ = """The gain grid of ``[sweep]``: candidates of each gain of the controller.

``gamma1`` / ``gamma2`` (``eta1`` / ``eta2``) give the two gains of a pair apart, instead
of ``gamma`` (``eta``) for both; the grid is their product.

Attributes
----------
<gain> : tuple
    The candidates of the gain (the unit and bound of its ``controller`` key).
"""
SweepKeys.__module__ = __name__


@dataclass(frozen=True)
class RegionKeys:
    """The ``[region]`` table.

    Attributes
    ----------
    offsets_m, directions, torque_limits_Nm : see their ``help``
        Each field is a :func:`~wmr_opt.config.key`; its type, unit, default and
        meaning are in its declaration and in ``docs/file_keys.md``.
    """

    offsets_m: tuple[float, ...] = key((0.05, 0.1, 0.2, 0.35, 0.5), "grid", unit="m",
                                       minimum=0.0, help="candidate initial offsets")
    directions: int = key(8, "integer", minimum=1, help="directions of the initial offset")
    torque_limits_Nm: tuple[float, ...] = key((0.0, 20.0), "grid", unit="N m", minimum=0.0,
                                              help="candidate wheel-torque limits (0: none)")


def _criterion_unit(unit: str) -> str:
    return "" if unit == "1" else unit


#: The ``[criteria]`` table: one optional bound per metric a study may use, declared from
#: :data:`wmr_opt.sim.metrics.METRICS` (an upper bound, a lower bound for
#: :data:`~wmr_opt.sim.metrics.LOWER_BOUND_METRICS`).
CriteriaKeys = make_dataclass("CriteriaKeys", [
    (m.name, float | None, key(None, "number", unit=_criterion_unit(m.unit), minimum=0.0,
                                optional=True,
                                help=f"{'lower' if m.larger_is_better else 'upper'} bound on "
                                     f"the {m.description}"))
    for m in METRICS if m.criterion], frozen=True)
CriteriaKeys.__doc__ = """The ``[criteria]`` table: an optional bound per criterion metric.

Attributes
----------
<metric> : float or None
    Bound on the metric (upper, or lower for a larger-is-better one), in its unit.
"""
CriteriaKeys.__module__ = __name__


@dataclass(frozen=True)
class DisturbanceKeys:
    """The keys ``[montecarlo]`` and ``[worstcase]`` share: batches and the disturbance.

    Attributes
    ----------
    batch, sinusoid_amplitude_Nm, sinusoid_frequency_hz : see their ``help``
        Each field is a :func:`~wmr_opt.config.key`; its type, unit, default and
        meaning are in its declaration and in ``docs/file_keys.md``.
    """

    batch: int = key(256, "integer", minimum=1, help="samples simulated together")
    sinusoid_amplitude_Nm: tuple[float, float] = key(
        (0.0, 0.0), "vector", length=2, unit="N m", minimum=0.0,
        help="amplitude of the sinusoidal wheel-torque disturbance (right, left)")
    sinusoid_frequency_hz: float = key(0.0, "number", unit="Hz", minimum=0.0,
                                       help="frequency of the sinusoidal disturbance")


@dataclass(frozen=True)
class MonteCarloKeys(DisturbanceKeys):
    """The ``[montecarlo]`` table (see :func:`_certification` for the sample count).

    Attributes
    ----------
    target_failure_probability, confidence, samples : see their ``help``
        Each field is a :func:`~wmr_opt.config.key`; its type, unit, default and
        meaning are in its declaration and in ``docs/file_keys.md``.
    """

    target_failure_probability: float | None = key(
        None, "number", minimum=0.0, exclusive=True, maximum=1.0, maximum_exclusive=True,
        optional=True, help="failure probability to certify (sizes samples)")
    confidence: float | None = key(
        None, "number", minimum=0.0, exclusive=True, maximum=1.0, maximum_exclusive=True,
        optional=True, help="confidence of the failure-probability bound (0.95 when "
                            "absent and needed)")
    samples: int | None = key(None, "integer", minimum=1, optional=True,
                              help="samples (absent: 1000, or the fewest that certify "
                                   "target_failure_probability)")


@dataclass(frozen=True)
class WorstCaseKeys(DisturbanceKeys):
    """The ``[worstcase]`` table.

    Attributes
    ----------
    samples, metric, maxiter, popsize : see their ``help``
        Each field is a :func:`~wmr_opt.config.key`; its type, unit, default and
        meaning are in its declaration and in ``docs/file_keys.md``.
    """

    samples: int = key(256, "integer", minimum=1, help="samples of the initial population")
    metric: str = key("max_error_m", "string", choices=CRITERIA_METRICS,
                      help="metric the search maximises")
    maxiter: int = key(15, "integer", minimum=1, help="generations of the search")
    popsize: int = key(8, "integer", minimum=2, help="population size factor of the search")


@dataclass(frozen=True)
class TuneKeys:
    """The ``[tune]`` table (the candidate gains come from ``[sweep]``).

    Attributes
    ----------
    objective, quantile, max_peak_torque_Nm, max_torque_variation_Nm_per_s,
    refine_evaluations, max_failure_probability, confidence, verify_samples,
    tune_boundary_layer : see their ``help``
        Each field is a :func:`~wmr_opt.config.key`; its type, unit, default and
        meaning are in its declaration and in ``docs/file_keys.md``.
    """

    objective: str = key("rms_error_m", "string", choices=CRITERIA_METRICS,
                         help="metric the tuning minimises")
    quantile: float = key(1.0, "number", minimum=0.0, maximum=1.0,
                          help="quantile of the objective over the samples (1: the worst)")
    max_peak_torque_Nm: float = key(0.0, "number", unit="N m", minimum=0.0,
                                    help="bound on the peak wheel torque (0: none)")
    max_torque_variation_Nm_per_s: float = key(
        0.0, "number", unit="N m/s", minimum=0.0,
        help="bound on the wheel torque's variation (0: none)")
    refine_evaluations: int = key(60, "integer", minimum=0,
                                  help="evaluations of the local refinement")
    max_failure_probability: float = key(
        0.01, "number", minimum=0.0, exclusive=True, maximum=1.0, maximum_exclusive=True,
        help="failure probability the tuned gains must be verified below")
    confidence: float = key(0.95, "number", minimum=0.0, exclusive=True, maximum=1.0,
                            maximum_exclusive=True, help="confidence of that verification")
    verify_samples: int | None = key(
        None, "integer", minimum=1, optional=True,
        help="Monte Carlo samples of the verification (absent: the fewest that certify "
             "max_failure_probability)")
    tune_boundary_layer: bool = key(True, "boolean", help="tune the boundary layer too")


def spec_hash(resolved: dict[str, Any]) -> str:
    """SHA-256 of the canonical JSON of a resolved spec."""
    text = json.dumps(resolved, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()


@dataclass(frozen=True)
class StudySpec:
    """A resolved study specification.

    Attributes
    ----------
    name : str
        Study name (defaults to the file's stem).
    kind : str
        One of :data:`KINDS`.
    scenario : dict
        The resolved scenario (as :attr:`wmr_opt.sim.scenario.Scenario.resolved`).
    criteria : dict
        Metric name -> bound (upper bound, or lower bound for
        :data:`LOWER_BOUND_METRICS`).
    params : dict
        The kind's parameters, defaults filled in.
    points_per_task : int
        Points evaluated together in one vectorised task (0 = automatic).
    resolved : dict
        Everything above, as stored and hashed.
    conditions : list of dict
        The sweep's scenario conditions (:func:`wmr_opt.study.axes.conditions`): each
        ``conditions`` (axis -> label) and ``scenario`` (the tables it replaces); empty
        when ``[sweep]`` has no scenario axis.
    """

    name: str
    kind: str
    scenario: dict[str, Any]
    criteria: dict[str, float]
    params: dict[str, Any]
    points_per_task: int
    resolved: dict[str, Any]
    conditions: list[dict[str, Any]] = field(default_factory=list)

    @property
    def hash(self) -> str:
        """Hash of :attr:`resolved`."""
        return spec_hash(self.resolved)

    def build_scenario(self) -> Scenario:
        """The scenario object (validated again; cheap)."""
        return scenario_from_dict(self.scenario)


def _criteria(table: Table) -> dict[str, float]:
    """The bounds given, in the file's order."""
    values = table_values(read_table(CriteriaKeys, table))
    return {metric: values[metric] for metric in table.data}


def _certification(keys: MonteCarloKeys) -> dict[str, Any]:
    """``samples`` of a Monte Carlo, sized from ``target_failure_probability`` if given.

    With a target, the default sample count is the fewest that bound the failure
    probability by it at ``confidence`` (default 0.95) with no failure; a smaller
    ``samples`` is an error naming both keys. ``confidence`` alone sets the confidence of
    the reported bound. Neither key is resolved when absent (older specs keep their hash).
    """
    p: dict[str, Any] = {}
    target = keys.target_failure_probability
    if target is not None:
        p["target_failure_probability"] = target
    if keys.confidence is not None or p:
        p["confidence"] = 0.95 if keys.confidence is None else keys.confidence
    if target is None:
        p["samples"] = 1000 if keys.samples is None else keys.samples
        return p
    confidence = p["confidence"]
    needed = zero_failure_samples(target, confidence)
    p["samples"] = needed if keys.samples is None else keys.samples
    if p["samples"] < needed:
        raise ConfigError(
            f"montecarlo.samples: expected at least {needed} (the samples that bound the "
            f"failure probability by montecarlo.target_failure_probability = {target:g} at "
            f"montecarlo.confidence = {confidence:g} with no failure), got {p['samples']}; "
            "leave montecarlo.samples out to use that count")
    return p


def _tune(table: Table) -> dict[str, Any]:
    """The ``[tune]`` options, the verification's sample count resolved."""
    keys = read_table(TuneKeys, table)
    p = {k: v for k, v in table_values(keys).items() if k != "verify_samples"}
    needed = zero_failure_samples(keys.max_failure_probability, keys.confidence)
    p["verify_samples"] = needed if keys.verify_samples is None else keys.verify_samples
    if p["verify_samples"] < needed:
        raise ConfigError(
            f"tune.verify_samples: expected at least {needed} (the Monte Carlo samples "
            f"that bound the failure probability by tune.max_failure_probability = "
            f"{keys.max_failure_probability:g} at confidence {keys.confidence:g} with no "
            f"failure), got {p['verify_samples']}")
    p["tune_boundary_layer"] = p.pop("tune_boundary_layer")  # resolved last, as it was
    return p


def _disturbance(keys: DisturbanceKeys) -> dict[str, Any]:
    """The keys ``[montecarlo]`` and ``[worstcase]`` share, resolved."""
    values = table_values(keys)
    return {name: values[name] for name, _s, _d, _r in key_fields(DisturbanceKeys)}


def _kind_params(kind: str, table: Table, tune_table: Table | None = None) -> dict[str, Any]:
    """The kind's parameters.

    ``tune`` takes its grid from ``[sweep]`` and its options from ``[tune]``.
    """
    if kind == "sweep":
        return _gain_grid(table)
    if kind == "tune":
        return {**_gain_grid(table), **_tune(tune_table)}
    if kind == "montecarlo":
        mc = read_table(MonteCarloKeys, table)
        return {**_certification(mc), **_disturbance(mc)}
    if kind == "worstcase":
        wc = read_table(WorstCaseKeys, table)
        return {"samples": wc.samples, **_disturbance(wc), "metric": wc.metric,
                "maxiter": wc.maxiter, "popsize": wc.popsize}
    return table_values(read_table(RegionKeys, table))


def _gain_grid(table: Table) -> dict[str, Any]:
    """The gain grid of ``[sweep]``: each gain's candidates, the two gains' product."""
    keys = read_table(SweepKeys, table)
    out = table_values(keys)

    def pairs(both: str, first: str, second: str) -> list[list[float]]:
        one, two = getattr(keys, first), getattr(keys, second)
        if one is None and two is None:
            return [[g, g] for g in getattr(keys, both)]
        if table.has(both):
            raise ConfigError(f"{table.path}.{both}: give {table.path}.{both} or "
                              f"{table.path}.{first} / {second}, not both")
        default = getattr(SweepKeys, both)
        return [[a, b] for a in (default if one is None else one)
                for b in (default if two is None else two)]

    gamma = pairs("gamma", "gamma1", "gamma2")
    eta = pairs("eta", "eta1", "eta2")
    return {"gamma": gamma, "rho": out["rho"], "eta": eta,
            "boundary_layer": out["boundary_layer"],
            "wheel_torque_limit_Nm": out["wheel_torque_limit_Nm"]}


def load_spec(path: str | Path) -> StudySpec:
    """Read, validate and resolve a study spec file."""
    path = Path(path)
    return spec_from_dict(load_toml(path), base_dir=path.parent, default_name=path.stem)


def spec_from_dict(data: dict[str, Any], base_dir: Path | None = None,
                   default_name: str = "study") -> StudySpec:
    """Build a :class:`StudySpec` from a parsed TOML document."""
    base_dir = base_dir or Path.cwd()
    root = Table(data, "")
    study = read_table(StudyKeys, root.table("study"))
    name = default_name if study.name is None else study.name
    kind, scenario_file = study.kind, study.scenario
    description, points_per_task = study.description, study.points_per_task
    overrides = root.raw("scenario", {}) if "scenario" in data else {}
    if not isinstance(overrides, dict):
        raise ConfigError("scenario: expected a table of scenario tables")
    scen_base: dict[str, Any] = {}
    scen_dir = base_dir
    if scenario_file is not None:
        scen_path = (base_dir / scenario_file).resolve()
        scen_base = load_toml(scen_path)
        scen_dir = scen_path.parent
    raw_scenario = merge_tables(scen_base, overrides)
    try:
        scenario = scenario_from_dict(raw_scenario, base_dir=scen_dir)
    except ConfigError as err:
        raise ConfigError(f"scenario: {err}") from None
    criteria = _criteria(root.table("criteria"))
    conditions: list[dict[str, Any]] = []
    if kind in ("sweep", "tune"):
        sweep_table = root.table("sweep")
        axes = _read_scenario_axes(kind, sweep_table, raw_scenario, scen_dir)
        tune_table = root.table("tune") if kind == "tune" else None
        params = _kind_params(kind, sweep_table, tune_table)
        if axes:
            params["axes"] = scenario_axes.resolved_axes(axes)
            conditions = scenario_axes.conditions(axes, _resolver(scen_dir), raw_scenario,
                                                  scenario.resolved)
    else:
        params = _kind_params(kind, root.table(kind))
    root.finish()
    resolved = {"study": {"name": name, "kind": kind, "description": description,
                          "points_per_task": points_per_task},
                "scenario": scenario.resolved, "criteria": criteria, kind: params}
    return StudySpec(name, kind, scenario.resolved, criteria, params, points_per_task,
                     resolved, conditions)


def _resolver(scen_dir: Path) -> scenario_axes.Resolver:
    def resolve(data: dict[str, Any]) -> dict[str, Any]:
        return scenario_from_dict(data, base_dir=scen_dir).resolved
    return resolve


def _read_scenario_axes(kind: str, table: Table, raw_scenario: dict[str, Any],
                        scen_dir: Path) -> dict[str, dict[str, Any]]:
    """The scenario axes of ``[sweep]`` (its keys that are not gains), marked as read.

    A ``tune`` study takes none: its scenario is one fixed condition.
    """
    names = [k for k in table.data if k not in scenario_axes.GAIN_KEYS]
    if not names:
        return {}
    if kind == "tune":
        first = scenario_axes.AXES_TABLE if names[0] == scenario_axes.AXES_TABLE else \
            f'"{names[0]}"'
        raise ConfigError(f"sweep.{first}: a tune study takes no scenario axis (its "
                          "tuned gains are verified under one scenario); set the key in "
                          "[scenario.<table>], or run a sweep study over it")
    data = {k: table.raw(k) for k in names}
    return scenario_axes.read_axes(data, _resolver(scen_dir), raw_scenario)
