"""The run spec: a scenario file with a ``[run]`` table (``studies/paper.toml``).

The ``[run]`` table names the run and has one sub-table per stage of
:data:`wmr_opt.pipeline.registry.REGISTRY`, whose entries declare the keys each takes.
A study stage's table names a study spec file (``study = "gain_sweep.toml"``) and may
override its keys with dotted names (``"montecarlo.samples" = 8192``). Sizes for other
scales sit in ``[run.smoke.<stage>]`` and ``[run.full.<stage>]`` and are merged over the
stage's table when the run uses that scale (``--scale``, or ``[run] scale``).

A spec may extend another (``[run] extends = "paper.toml"``): the scenario is then the
base file's, and the ``[run]`` tables are merged over the base's key by key. Paths are
relative to the file that writes them.
"""

from __future__ import annotations

import copy
import logging
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from wmr_opt.config import Table, key_rows, load_toml, merge_tables, read_table, table_values
from wmr_opt.errors import ConfigError
from wmr_opt.pipeline.registry import REGISTRY, STAGE_DEFS, STAGE_NAMES

logger = logging.getLogger(__name__)

#: The run's scales: ``smoke`` (CI, under 2 min), ``default`` (at most 5 min on 2 cores),
#: ``full`` (the larger sizes).
SCALES = ("smoke", "default", "full")

@dataclass(frozen=True)
class RunSpec:
    """A resolved run spec.

    Attributes
    ----------
    name : str
        The run's name (``[run] name``, default: the file's stem).
    path : pathlib.Path
        The spec file.
    scenario_file : pathlib.Path
        The file whose scenario tables the run uses (the spec itself, or its base).
    scale : str
        One of :data:`SCALES`.
    stages : dict
        Stage name -> its settings, with the scale's overrides merged and paths absolute.
    """

    name: str
    path: Path
    scenario_file: Path
    scale: str
    stages: dict[str, dict[str, Any]]

    def scenario_tables(self, drop: tuple[str, ...] = ()) -> dict[str, Any]:
        """The scenario file's tables, read afresh, without ``[run]`` and ``drop``.

        Parameters
        ----------
        drop : tuple of str
            Further tables to leave out (e.g. ``("samples",)`` for one sample).

        Returns
        -------
        dict
            A new document each call (the caller may change it).
        """
        data = load_toml(self.scenario_file, "scenario file")
        for table in ("run", *drop):
            data.pop(table, None)
        return data

    def resolved(self) -> dict[str, Any]:
        """The resolved run table, as written to ``run.json`` (paths as text)."""
        return {"name": self.name, "spec": str(self.path),
                "scenario": str(self.scenario_file), "scale": self.scale,
                "stages": {k: _plain(v) for k, v in self.stages.items()}}


def _plain(value: Any) -> Any:
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, Path):
        return str(value)
    return value



def _resolve_paths(run: dict[str, Any], base_dir: Path) -> dict[str, Any]:
    """Make the path keys of every stage table (and of the scale tables) absolute."""
    out = copy.deepcopy(run)
    tables = [(s, out.get(s.name)) for s in REGISTRY]
    tables += [(s, t.get(s.name)) for scale in ("smoke", "full")
               if isinstance(t := out.get(scale), dict) for s in REGISTRY]
    for stage, table in tables:
        if not isinstance(table, dict):
            continue
        for key in stage.path_keys:
            if isinstance(table.get(key), str):
                table[key] = str((base_dir / table[key]).resolve())
    return out


def _read_run_table(path: Path, seen: tuple[Path, ...] = ()) -> tuple[dict[str, Any], Path]:
    """The file's ``[run]`` table merged over its base's, and the scenario's file."""
    data = load_toml(path, "run spec")
    run = data.get("run")
    if not isinstance(run, dict):
        raise ConfigError(f"{path}: expected a [run] table (the pipeline's stages); a "
                          f"scenario without one runs with 'wmr-opt simulate'")
    run = _resolve_paths(run, path.parent)
    base = run.pop("extends", None)
    if base is None:
        return run, path
    if not isinstance(base, str):
        raise ConfigError(f"run.extends: expected the path of a run spec, got {base!r}")
    scenario_tables = sorted(k for k in data if k != "run")
    if scenario_tables:
        raise ConfigError(f"{path}: a spec with run.extends takes its scenario from "
                          f"{base}; remove the table(s) {', '.join(scenario_tables)}")
    base_path = (path.parent / base).resolve()
    if base_path in seen or base_path == path.resolve():
        raise ConfigError(f"run.extends: {base} extends itself (circle of run specs)")
    base_run, scenario_file = _read_run_table(base_path, (*seen, path.resolve()))
    base_run.pop("name", None)
    return merge_tables(base_run, run, dotted_leaves=True), scenario_file


def _stage_settings(stage: str, table: Table) -> dict[str, Any]:
    """One stage's settings as plain values.

    Its declared keys with their defaults (:func:`~wmr_opt.config.read_table`, which
    names the key of any error and refuses unknown keys), its whole sub-tables and (study
    stages) the dotted keys that override its study spec.
    """
    declared = STAGE_DEFS[stage]
    settings: dict[str, Any] = {}
    for name, help_text in declared.tables.items():
        value = table.raw(name, {})
        if not isinstance(value, dict):
            raise ConfigError(f"run.{stage}.{name}: expected a table ({help_text}), got "
                              f"{value!r}")
        settings[name] = value
    if declared.study:
        for name in [k for k in table.data if "." in k]:
            settings[name] = table.raw(name)
    values = table_values(read_table(declared.keys, table))
    return {**values, **settings}


def load_run_spec(path: str | Path, scale: str | None = None) -> RunSpec:
    """Read and validate a run spec file.

    Parameters
    ----------
    path : path
        The spec (a scenario file with a ``[run]`` table).
    scale : str, optional
        One of :data:`SCALES`; default ``[run] scale``, else ``"default"``.

    Returns
    -------
    RunSpec

    Raises
    ------
    ConfigError
        Naming the key and what was expected.
    """
    path = Path(path).resolve()
    run, scenario_file = _read_run_table(path)
    root = Table(run, "run")
    name = root.string("name", path.stem)
    chosen = scale if scale is not None else root.string("scale", "default", choices=SCALES)
    if chosen not in SCALES:
        raise ConfigError(f"scale: expected one of {', '.join(SCALES)}, got {chosen!r}")
    if scale is not None:
        root.raw("scale", None)
    overrides: dict[str, Any] = {}
    for other in ("smoke", "full"):
        table = root.raw(other, {})
        if not isinstance(table, dict) or any(k not in STAGE_NAMES for k in table):
            bad = [k for k in (table if isinstance(table, dict) else {}) if k not in STAGE_NAMES]
            raise ConfigError(f"run.{other}: expected tables named after stages "
                              f"({', '.join(STAGE_NAMES)}), got {bad or table!r}")
        if other == chosen:
            overrides = table
    stages = {}
    for stage in STAGE_NAMES:
        merged = merge_tables(root.raw(stage, {}), overrides.get(stage, {}), dotted_leaves=True)
        stages[stage] = _stage_settings(stage, Table(merged, f"run.{stage}"))
    root.finish()
    logger.info("run spec %s: scale %s, scenario %s", path, chosen, scenario_file)
    return RunSpec(name, path, scenario_file, chosen, stages)


def stage_key_table_markdown() -> str:
    """The table of every stage's keys (docs/pipeline.md), generated from the registry.

    Returns
    -------
    str
        Markdown table rows, one per key.
    """
    lines = ["| key | default | unit | meaning |", "| --- | --- | --- | --- |"]
    for stage in REGISTRY:
        for name, default, unit, help_text in key_rows(stage.keys, f"run.{stage.name}"):
            lines.append(f"| `{name}` | {default} | {unit} | "
                         f"{help_text.replace('|', chr(92) + '|')} |")
        for name, help_text in stage.tables.items():
            lines.append(f"| `run.{stage.name}.{name}` | table | | {help_text} |")
    lines.append('| `run.<study stage>."table.key"` | | | a key of the stage\'s study '
                 "spec, overridden (`\"scenario.table.key\"` for its scenario tables) |")
    return "\n".join(lines) + "\n"
