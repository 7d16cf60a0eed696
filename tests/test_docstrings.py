"""Every public module, function and class of wmr_opt has a docstring (numpydoc style)."""

from __future__ import annotations

import importlib
import inspect
import pkgutil

import pytest

import wmr_opt

MODULES = sorted(m.name for m in pkgutil.walk_packages(wmr_opt.__path__, "wmr_opt.")
                 if not m.name.endswith("__main__"))


@pytest.mark.parametrize("name", MODULES)
def test_public_names_have_docstrings(name):
    module = importlib.import_module(name)
    assert module.__doc__, f"{name} has no module docstring"
    for attr, obj in vars(module).items():
        if attr.startswith("_") or not (inspect.isfunction(obj) or inspect.isclass(obj)):
            continue
        if getattr(obj, "__module__", None) != module.__name__:
            continue
        doc = inspect.getdoc(obj)
        assert doc, f"{name}.{attr} has no docstring"
        if inspect.isclass(obj) and not issubclass(obj, BaseException):
            params = [p for p in inspect.signature(obj).parameters if p not in ("self", "cls")]
            if params and "\n" in doc:
                assert "Parameters" in doc or "Attributes" in doc, \
                    f"{name}.{attr}: document the fields (Parameters or Attributes)"
