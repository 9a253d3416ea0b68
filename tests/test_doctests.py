"""Run the ``Examples`` of every module of the dfcn package as doctests.

The modules are collected by walking the package, so that new modules take
part without being listed here.
"""

import doctest
import importlib
import pkgutil

import numpy as np
import pytest

import dfcn

_MODULES = sorted(m.name for m in pkgutil.walk_packages(dfcn.__path__,
                                                        prefix="dfcn."))
_FLAGS = doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE


def _tests(name):
    module = importlib.import_module(name)
    finder = doctest.DocTestFinder(exclude_empty=True)
    globs = {**vars(module), "np": np}
    return [t for t in finder.find(module, name, globs=globs)
            if t.examples]


def test_package_has_examples():
    """Every module the walk finds is importable, and the public API has
    examples to run."""
    assert "dfcn.spectrum" in _MODULES and "dfcn.star" in _MODULES
    assert sum(len(_tests(name)) for name in _MODULES) >= 20


@pytest.mark.parametrize("name", _MODULES)
def test_examples_run(name):
    runner = doctest.DocTestRunner(optionflags=_FLAGS)
    with np.printoptions(legacy=False):
        for test in _tests(name):
            runner.run(test)
    result = runner.summarize(verbose=False)
    assert result.failed == 0, f"{result.failed} doctest(s) failed in {name}"
