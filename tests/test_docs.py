"""Documentation tests: every public callable is documented; doctest examples run."""

from __future__ import annotations

import doctest
import importlib
import inspect
import pkgutil
import warnings

import pytest

import ehafdd

MODULES = sorted(
    m.name
    for m in pkgutil.walk_packages(ehafdd.__path__, prefix="ehafdd.")
    if not m.name.split(".")[-1].startswith("_") and ".cli." not in m.name + "."
)


def _public(mod):
    names = getattr(mod, "__all__", None)
    if names is None:
        names = [n for n in dir(mod) if not n.startswith("_")]
    for name in names:
        obj = getattr(mod, name)
        if (inspect.isfunction(obj) or inspect.isclass(obj)) and getattr(obj, "__module__", "").startswith("ehafdd"):
            yield name, obj


@pytest.mark.parametrize("modname", MODULES)
def test_public_api_documented(modname):
    mod = importlib.import_module(modname)
    assert mod.__doc__, f"{modname} has no module docstring"
    missing = [name for name, obj in _public(mod) if not inspect.getdoc(obj)]
    assert not missing, f"{modname}: undocumented public names {missing}"


@pytest.mark.parametrize("modname", MODULES)
def test_doctests(modname):
    mod = importlib.import_module(modname)
    finder = doctest.DocTestFinder(exclude_empty=True)
    runner = doctest.DocTestRunner(optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        for test in finder.find(mod, modname, globs={**vars(mod), "np": __import__("numpy")}):
            runner.run(test)
    res = runner.summarize(verbose=False)
    assert res.failed == 0, f"{res.failed} doctest failure(s) in {modname}"
