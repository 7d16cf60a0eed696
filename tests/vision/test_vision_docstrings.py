"""Every public function and class of wmr_opt.vision is documented (numpydoc sections)."""

from __future__ import annotations

import importlib
import inspect

import pytest

MODULES = ["sensor", "model", "nlp", "tsai", "homography", "localize", "detect", "figures",
           "synthetic"]


@pytest.mark.parametrize("name", MODULES)
def test_public_names_have_docstrings(name):
    module = importlib.import_module(f"wmr_opt.vision.{name}")
    assert module.__doc__
    for attr, obj in vars(module).items():
        if attr.startswith("_") or not (inspect.isfunction(obj) or inspect.isclass(obj)):
            continue
        if getattr(obj, "__module__", None) != module.__name__:
            continue
        doc = inspect.getdoc(obj)
        assert doc, f"{name}.{attr} has no docstring"
        params = [p for p in inspect.signature(obj).parameters if p not in ("self", "cls")]
        if inspect.isclass(obj) and "\n" in doc and params:
            assert "Parameters" in doc, f"{name}.{attr}: document the fields"
