"""The top-level API: light to import, every exported name resolves and is documented."""

from __future__ import annotations

import ast
import importlib
import inspect
import json
import pydoc
import subprocess
import sys
from pathlib import Path

import pytest

import wmr_opt
import wmr_opt.api

ROOT = Path(__file__).resolve().parents[1]
HEAVY = ("casadi", "cvxpy", "cv2", "scipy")

#: Facade functions of :mod:`wmr_opt.api` and the function each one calls.
WRAPPED = {
    "load_map": "wmr_opt.planning.geometry",
    "plan_path": "wmr_opt.planning.pipeline",
    "load_scenario": "wmr_opt.sim.scenario",
    "load_spec": "wmr_opt.study.spec",
    "load_tuned": "wmr_opt.control.tuned",
}


def _in_fresh_python(code: str) -> dict:
    """Run ``code`` in a new interpreter; it prints one JSON object, returned here."""
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          cwd=ROOT, timeout=300)
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout.splitlines()[-1])


def test_import_loads_no_heavy_dependency():
    got = _in_fresh_python(
        "import json, sys\n"
        "import wmr_opt\n"
        f"heavy = sorted({{m for m in sys.modules if m.split('.')[0] in {HEAVY!r}}})\n"
        "ours = sorted(m for m in sys.modules if m.startswith('wmr_opt'))\n"
        "print(json.dumps({'heavy': heavy, 'ours': ours}))\n")
    assert got["heavy"] == []
    # the root, its version and the exceptions; nothing else until a name is used
    assert got["ours"] == ["wmr_opt", "wmr_opt._version", "wmr_opt.errors"]


def test_every_exported_name_resolves_in_a_fresh_interpreter():
    got = _in_fresh_python(
        "import json, wmr_opt\n"
        "out = {n: type(getattr(wmr_opt, n)).__name__ for n in wmr_opt.__all__}\n"
        "print(json.dumps(out))\n")
    assert sorted(got) == sorted(wmr_opt.__all__)
    assert got["__version__"] == "str"
    for name, kind in got.items():
        if name != "__version__":
            assert kind in ("function", "type", "ABCMeta"), (name, kind)


def test_a_trajectory_needs_no_scipy():
    got = _in_fresh_python(
        "import json, sys, wmr_opt\n"
        "ref = wmr_opt.CircleTrajectory(center_m=(0.0, 0.0), radius_m=0.5, speed_mps=0.1)\n"
        "at = ref.evaluate(0.0)\n"
        "xy = [float(at.x[0]), float(at.y[0])]\n"
        "print(json.dumps({'xy': xy, 'scipy': 'scipy' in sys.modules}))\n")
    assert got["scipy"] is False
    assert got["xy"] == pytest.approx([0.5, 0.0], abs=1e-12)  # on the circle, at angle 0


def test_names_resolve_to_the_objects_of_their_modules():
    assert wmr_opt.Scenario is importlib.import_module("wmr_opt.sim.scenario").Scenario
    assert wmr_opt.run_study is importlib.import_module("wmr_opt.study.runner").run_study
    assert wmr_opt.ConfigError is importlib.import_module("wmr_opt.errors").ConfigError
    assert set(wmr_opt.__all__) <= set(dir(wmr_opt))
    with pytest.raises(AttributeError, match="no attribute 'plan'"):
        _ = wmr_opt.plan


def test_type_checkers_see_every_lazy_name():
    """The ``if TYPE_CHECKING:`` imports name exactly the lazily imported names."""
    tree = ast.parse((ROOT / "wmr_opt" / "__init__.py").read_text())
    guarded = [node for node in tree.body if isinstance(node, ast.If)
               and isinstance(node.test, ast.Name) and node.test.id == "TYPE_CHECKING"]
    assert len(guarded) == 1
    seen = {}
    for node in guarded[0].body:
        assert isinstance(node, ast.ImportFrom)
        seen.update({alias.name: node.module for alias in node.names})
    assert seen == wmr_opt._LAZY
    eager = {"__version__"} | {n for n in wmr_opt.__all__
                               if isinstance(getattr(wmr_opt, n), type)
                               and issubclass(getattr(wmr_opt, n), wmr_opt.WmrOptError)}
    assert set(wmr_opt.__all__) == eager | set(wmr_opt._LAZY)


@pytest.mark.parametrize("name", [n for n in wmr_opt.__all__ if n != "__version__"])
def test_help_documents_every_name(name):
    obj = getattr(wmr_opt, name)
    text = pydoc.render_doc(obj, renderer=pydoc.plaintext)
    doc = inspect.getdoc(obj)
    assert doc and doc.splitlines()[0] in text
    if inspect.isfunction(obj):
        params = [p for p in inspect.signature(obj).parameters if p not in ("self", "cls")]
        if params:
            assert "Parameters\n----------" in doc, f"{name}: no Parameters section"
            for p in params:
                assert p in doc.split("Parameters\n----------")[1], f"{name}: {p} undocumented"
        assert "Returns\n-------" in doc, f"{name}: no Returns section"


@pytest.mark.parametrize("name", sorted(WRAPPED))
def test_facade_functions_keep_the_signature_they_call(name):
    implementation = getattr(importlib.import_module(WRAPPED[name]), name)
    facade = getattr(wmr_opt, name)
    assert facade is getattr(wmr_opt.api, name)
    ours = [(p.name, p.kind, p.default) for p in inspect.signature(facade).parameters.values()]
    theirs = [(p.name, p.kind, p.default)
              for p in inspect.signature(implementation).parameters.values()]
    assert ours == theirs


def test_plan_path_and_load_map_raise_the_documented_errors(tmp_path):
    bad = tmp_path / "map.toml"
    bad.write_text("bounds = [0, 0, 1, 1]\nobstacles = []\nstart = [0.5, 0.5]\n")
    with pytest.raises(wmr_opt.ConfigError, match="goal: required key is missing"):
        wmr_opt.load_map(bad)
    bad.write_text("bounds = [0, 0, 1, 1]\nobstacles = [[[0.2, 0], [0.3, 0], [0.3, 1], "
                   "[0.2, 1]]]\nstart = [0.1, 0.5]\ngoal = [0.9, 0.5]\n")
    with pytest.raises(wmr_opt.NoPathError):
        wmr_opt.plan_path(wmr_opt.load_map(bad))
