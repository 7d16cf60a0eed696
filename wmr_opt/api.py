"""Documented entry points of the top-level API: plan a map, load a scenario, a study, a tune.

Re-exported by :mod:`wmr_opt` (``wmr_opt.plan_path`` etc.), with the docstrings a user
reads in ``help()``. Each function imports the sub-package that does the work when it is
called, so ``import wmr_opt`` stays light, and calls it with the same arguments. The other
entry points (:func:`~wmr_opt.study.runner.run_study`,
:func:`~wmr_opt.pipeline.spec.load_run_spec`, :func:`~wmr_opt.pipeline.runner.run_pipeline`)
are re-exported as they are.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from wmr_opt.control.tuned import TunedConfig
    from wmr_opt.planning.geometry import PlanningMap
    from wmr_opt.planning.pipeline import PlanResult
    from wmr_opt.sim.scenario import Scenario
    from wmr_opt.study.spec import StudySpec


def load_map(path: str | Path) -> PlanningMap:
    """Read and validate a planning map (what ``wmr-opt plan MAP`` reads).

    Parameters
    ----------
    path : str or pathlib.Path
        A ``.toml`` or ``.json`` file with ``bounds = [xmin, ymin, xmax, ymax]`` [m],
        ``obstacles`` (a list of polygons, each a list of ``[x, y]`` [m]), ``start`` and
        ``goal`` [m], and optionally ``robot_radius_m``, ``clearance_m``, ``speed_mps``,
        ``start_heading_deg``, ``max_curvature_per_m``, ``max_accel_mps2``,
        ``max_curvature_rate_per_m2`` and a ``[timing]`` table (see ``wmr-opt plan
        --help``), e.g. ``studies/maps/paper_map.toml``.

    Returns
    -------
    PlanningMap
        The map in SI units (headings in rad).

    Raises
    ------
    ConfigError
        If the file cannot be read or parsed, or a key is unknown or malformed (the message
        names the file and the key).
    GeometryError
        If the bounds enclose no area (xmin >= xmax or ymin >= ymax).
    """
    from wmr_opt.planning.geometry import load_map as _load_map

    return _load_map(path)


def plan_path(planning_map: PlanningMap, disk_sides: int = 16) -> PlanResult:
    """Plan the shortest collision-free path of a map, smooth it and time it.

    The obstacles and walls are grown by the robot's radius and clearance, the shortest
    path is found on the visibility graph, smoothed (curvature-continuous where it can
    be, verified to stay in free space) and timed at the map's cruise speed with ramps:
    the same plan as ``wmr-opt plan MAP`` with its default cruise timing.

    Parameters
    ----------
    planning_map : PlanningMap
        A map, e.g. from :func:`load_map`.
    disk_sides : int
        Sides of the polygon that approximates the robot's disk footprint when the
        obstacles are grown.

    Returns
    -------
    PlanResult
        Every intermediate result: ``shortest`` (the polyline, ``length_m`` [m]),
        ``smoothed`` (the smooth path, ``path.length_m`` [m], and its ``method``) and
        ``trajectory``, the timed reference (a :class:`~wmr_opt.trajectory.Trajectory`
        with ``duration_s`` [s] and ``evaluate(t)``).

    Raises
    ------
    GeometryError
        If an obstacle polygon is invalid (the message names its index), or the start or
        goal lies inside a grown obstacle or outside the bounds.
    NoPathError
        If no collision-free path joins the start and the goal.
    """
    from wmr_opt.planning.pipeline import plan_path as _plan_path

    return _plan_path(planning_map, disk_sides)


def load_scenario(path: str | Path) -> Scenario:
    """Read and validate a scenario file (what ``wmr-opt simulate SCENARIO`` reads).

    Parameters
    ----------
    path : str or pathlib.Path
        A TOML scenario, e.g. ``studies/paper.toml`` (the README's table lists its keys;
        every key is optional, unknown keys are errors). Relative paths inside it (a plan
        reference's ``map``, a calibration) are taken from the file's folder.

    Returns
    -------
    Scenario
        The resolved scenario; ``Scenario.run()`` simulates it and returns a
        :class:`~wmr_opt.sim.batch.BatchResult` whose ``metrics`` map each metric name
        (e.g. ``"max_error_m"`` [m], ``"peak_wheel_torque_Nm"`` [N m]) to an array with
        one value per sample.

    Raises
    ------
    ConfigError
        Naming the key and what was expected, for any unknown key or bad value.
    """
    from wmr_opt.sim.scenario import load_scenario as _load_scenario

    return _load_scenario(path)


def load_spec(path: str | Path) -> StudySpec:
    """Read, validate and resolve a study spec (what ``wmr-opt study run SPEC`` reads).

    Parameters
    ----------
    path : str or pathlib.Path
        A TOML study spec: a ``[study]`` table (``kind`` = ``"sweep"``, ``"montecarlo"``,
        ``"worstcase"``, ``"region"`` or ``"tune"``; ``scenario``, a scenario file relative
        to the spec), ``[scenario.*]`` overrides, the kind's table and ``[criteria]``, e.g.
        ``studies/quickstart_montecarlo.toml``.

    Returns
    -------
    StudySpec
        The resolved spec, defaults filled in; its ``hash`` names the study's store.

    Raises
    ------
    ConfigError
        Naming the key and what was expected.
    """
    from wmr_opt.study.spec import load_spec as _load_spec

    return _load_spec(path)


def load_tuned(path: str | Path, *, allow_unverified: bool = False) -> TunedConfig:
    """Read a tuned controller config, check its hash and its verification.

    Parameters
    ----------
    path : str or pathlib.Path
        ``tuned.toml`` as a tuning study writes it (``wmr-opt study run studies/tune.toml``),
        or a ``candidate.toml`` (unverified).
    allow_unverified : bool
        Accept a config whose verification did not pass (or never ran); the caller must
        say so in its output.

    Returns
    -------
    TunedConfig
        ``controller`` (the gains and options), ``nominal`` (the model they were tuned
        for), ``uncertainty`` (the box they were verified against), ``document`` (the
        whole file), ``hash`` and ``verified``.

    Raises
    ------
    ConfigError
        If a key is missing or malformed, the hash does not match the content (the file
        was edited or truncated), or the config is unverified and that was not allowed.
    """
    from wmr_opt.control.tuned import load_tuned as _load_tuned

    return _load_tuned(path, allow_unverified=allow_unverified)


def summarize_study(out_dir: str | Path) -> dict[str, Any]:
    """Analyse a finished study from its store; write ``summary.json`` (no HTML report).

    What ``wmr-opt study run`` writes after the last point: the analysis of the study's
    kind and, for a tuning study, ``tuned.toml`` when its verification passed (else
    ``candidate.toml``). ``wmr-opt study report OUT`` draws the HTML page from the same
    store.

    Parameters
    ----------
    out_dir : str or pathlib.Path
        The study's output folder (holding ``store.sqlite``), as passed to
        :func:`~wmr_opt.study.runner.run_study`.

    Returns
    -------
    dict
        The analysis, as in ``summary.json``: ``kind``, ``status`` (point counts) and the
        kind's results; for a Monte Carlo, ``montecarlo`` (``samples``, ``failures``,
        ``failure_rate``, ``failure_upper_95``, ``worst`` metric values [SI units], …)
        and ``vertices`` (the box's vertices: ``passed``, ``worst``, …).

    Raises
    ------
    StudyError
        If ``out_dir`` holds no study store.
    """
    from wmr_opt.study.finish import finish
    from wmr_opt.study.runner import require_store

    with require_store(out_dir) as store, store.shared_reads():
        return finish(out_dir, store)
