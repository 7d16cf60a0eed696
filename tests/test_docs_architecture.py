"""``docs/architecture.md`` names every module of the package, and only modules that exist.

The rules, checked here so the page cannot drift from the code:

* Every module file under ``wmr_opt/`` (``__init__.py`` files aside: a package is named by
  its folder) is named in ``docs/architecture.md`` by its file name (``smooth.py``), its
  path (``planning/smoothing/smooth.py``, with or without ``wmr_opt/``) or its dotted name
  (``wmr_opt.planning.smoothing.smooth`` or ``planning.smoothing.smooth``). A file name
  that several modules share (``plan.py``, ``codegen.py``...) names none of them alone: such
  a module is named by a path or dotted name long enough to be unique (``stages/plan.py``,
  ``deploy.codegen``).
* Every ``*.py`` name and every dotted name (``wmr_opt.x.y``, or ``x.y`` where ``x`` is a
  sub-package of ``wmr_opt``) that ``README.md`` or a page of ``docs/`` mentions exists. A
  name starting with ``tests/``, ``benchmarks/`` or ``.ci/`` is a path from the project's
  root; any other ``*.py`` name must be the end of the path of a file under ``wmr_opt/``
  (``smoothing/budget.py``); a dotted name must be a module, a package or an attribute of
  one (``wmr_opt.pipeline.registry.REGISTRY``, ``wmr_opt.plan_path``); a file name
  (``pipeline.md``) is no dotted name.
* The page's table of layers is ``pyproject.toml``'s import-linter contract, layer by layer.
"""

from __future__ import annotations

import importlib
import re
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "wmr_opt"
ARCHITECTURE = ROOT / "docs" / "architecture.md"
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
#: Generated pages of config keys, whose dotted names (``study.name``) are keys, not modules.
KEY_PAGES = (ROOT / "docs" / "file_keys.md", ROOT / "docs" / "scenarios.md")
ROOTED = ("tests/", "benchmarks/", ".ci/")

PY_NAME = re.compile(r"(?<![\w.\-/])((?:\.ci/)?[\w\-/]*\w\.py)\b")
DOTTED = re.compile(r"(?<![\w./\-])wmr_opt(?:\.\w+)+")
SUBPACKAGES = sorted(p.name for p in PACKAGE.iterdir() if (p / "__init__.py").is_file())
SHORT_DOTTED = re.compile(r"(?<![\w./\-])(?:" + "|".join(SUBPACKAGES) + r")(?:\.\w+)+")
FILE_SUFFIXES = {"py", "md", "toml", "json", "html", "h", "c", "j2", "csv", "png", "txt"}


def module_paths() -> list[tuple[str, ...]]:
    """The path parts (below ``wmr_opt/``) of every module file, ``__init__.py`` aside."""
    return sorted(p.relative_to(PACKAGE).parts for p in PACKAGE.rglob("*.py")
                  if p.name != "__init__.py")


def _mentioned(text: str, name: str) -> bool:
    return re.search(r"(?<![\w.\-/])(?:wmr_opt[./])?" + re.escape(name) + r"(?![\w/])",
                     text) is not None


def names_of(parts: tuple[str, ...], paths: list[tuple[str, ...]]) -> list[str]:
    """The names that name the module at ``parts``: path and dotted suffixes no other has."""
    others = [other for other in paths if other != parts]
    names = [".".join(("wmr_opt", *parts[:-1], parts[-1].removesuffix(".py")))]
    for i in range(len(parts)):
        suffix = parts[i:]
        if any(other[-len(suffix):] == suffix for other in others):
            continue
        names.append("/".join(suffix))
        if len(suffix) > 1:  # one word alone is no dotted name of a module
            names.append(".".join((*suffix[:-1], suffix[-1].removesuffix(".py"))))
    return names


def unnamed_modules(text: str) -> list[str]:
    """The modules (paths below ``wmr_opt/``) that ``text`` does not name."""
    paths = module_paths()
    return ["/".join(parts) for parts in paths
            if not any(_mentioned(text, name) for name in names_of(parts, paths))]


def missing_py_names(text: str) -> list[str]:
    """The ``*.py`` names of ``text`` that name no existing file."""
    files = ["/".join(p.relative_to(PACKAGE).parts) for p in PACKAGE.rglob("*.py")]
    missing = []
    for name in sorted(set(PY_NAME.findall(text))):
        if name.startswith(ROOTED):
            ok = (ROOT / name).is_file()
        else:
            bare = name.removeprefix("wmr_opt/")
            ok = any(f == bare or f.endswith("/" + bare) for f in files)
        if not ok:
            missing.append(name)
    return missing


def _resolves(dotted: str) -> bool:
    parts = dotted.split(".")
    for cut in range(len(parts), 0, -1):
        module_name = ".".join(parts[:cut])
        if not (PACKAGE.parent / (module_name.replace(".", "/") + ".py")).is_file() and \
                not (PACKAGE.parent / module_name.replace(".", "/") / "__init__.py").is_file():
            continue
        obj = importlib.import_module(module_name)
        for attr in parts[cut:]:
            if not hasattr(obj, attr):
                return False
            obj = getattr(obj, attr)
        return True
    return False


def missing_dotted_names(text: str, short_names: bool = True) -> list[str]:
    """The dotted names of ``text`` that are no module, package or attribute.

    ``wmr_opt.x.y``, and (with ``short_names``) ``x.y`` where ``x`` is a sub-package
    (``planning.geometry``); a file name (``pipeline.md``, ``analysis.py``) is none.
    """
    full = {name for name in DOTTED.findall(text)}
    short = {"wmr_opt." + name for name in SHORT_DOTTED.findall(text)
             if short_names and name.rsplit(".", 1)[1] not in FILE_SUFFIXES}
    return sorted(name.removeprefix("wmr_opt.") if name not in full else name
                  for name in full | short if not _resolves(name))


def test_every_module_is_named_in_the_architecture_page():
    missing = unnamed_modules(ARCHITECTURE.read_text())
    assert not missing, (
        f"docs/architecture.md does not name {len(missing)} module(s) of wmr_opt/ "
        "(add a row to its ownership tables, by path or a unique file name): "
        + ", ".join(missing))


def test_every_module_name_in_the_docs_exists():
    missing = {page.relative_to(ROOT).as_posix(): missing_py_names(page.read_text())
               + missing_dotted_names(page.read_text(), short_names=page not in KEY_PAGES)
               for page in PAGES}
    missing = {page: names for page, names in missing.items() if names}
    assert not missing, "names of modules that do not exist: " + "; ".join(
        f"{page}: {', '.join(names)}" for page, names in missing.items())


def test_the_rules_catch_what_they_should():
    text = "`stages/plan.py` and `smooth.py`, `wmr_opt.sim.kernel`, `analysis.border`"
    named = set(module_paths()) - {tuple(m.split("/")) for m in unnamed_modules(text)}
    named = {"/".join(parts) for parts in named}
    assert {"pipeline/stages/plan.py", "planning/smoothing/smooth.py", "sim/kernel.py",
            "analysis/border.py"} <= named
    # a shared file name alone names none of the modules that share it
    assert "commands/plan.py" not in named and "report/run_sections/plan.py" not in named
    assert missing_py_names("`nowhere.py`, `smoothing/budget.py`, `tests/none.py`") == [
        "nowhere.py", "tests/none.py"]
    assert missing_dotted_names("`wmr_opt.sim.kernel`, `wmr_opt.sim.nothing`, "
                                "`wmr_opt.pipeline.registry.REGISTRY`.") == ["wmr_opt.sim.nothing"]
    assert missing_dotted_names("planning.geometry, planning.nowhere, see pipeline.md, "
                                "`control.smc.SMCConfig`") == ["planning.nowhere"]


def _table_layers(text: str) -> list[set[str]]:
    section = text.split("\n## Layers\n", 1)[1].split("\n## ", 1)[0]
    rows = re.findall(r"^\| \d+ \| [^|]+ \| (.*) \|$", section, flags=re.M)
    return [set(re.findall(r"`(wmr_opt[\w.]*)`", row)) - {"wmr_opt.__main__"} for row in rows]


def test_the_layers_table_is_the_import_contract():
    """The page's layers, lowest first, are ``pyproject.toml``'s import-linter layers."""
    with open(ROOT / "pyproject.toml", "rb") as file:
        contracts = tomllib.load(file)["tool"]["importlinter"]["contracts"]
    layers = next(c["layers"] for c in contracts if c["type"] == "layers")
    contract = [set(re.findall(r"wmr_opt[\w.]*", layer)) for layer in reversed(layers)]
    assert _table_layers(ARCHITECTURE.read_text()) == contract, (
        "docs/architecture.md's table of layers differs from [tool.importlinter] in "
        f"pyproject.toml (lowest first): {contract}")
