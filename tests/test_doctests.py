"""The examples in precompute/'s docstrings run and print what they show (issue 16: they never ran).

Each module is imported as the package imports it (``structcolor.precompute.…``, relative
imports intact), so a module added by a later split is picked up without editing this file.
"""

from __future__ import annotations

import doctest
import importlib
import io
import pkgutil

import pytest

import structcolor.precompute as precompute

MODULES = sorted(m.name for m in pkgutil.walk_packages(precompute.__path__, "structcolor.precompute."))
FLAGS = doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE


def _run(name: str) -> tuple[doctest.TestResults, str]:
    mod = importlib.import_module(name)
    out = io.StringIO()
    runner = doctest.DocTestRunner(optionflags=FLAGS)
    for test in doctest.DocTestFinder(exclude_empty=True).find(mod, name):
        if test.examples:
            runner.run(test, out=out.write)
    return runner.summarize(verbose=False), out.getvalue()


@pytest.mark.parametrize("name", MODULES)
def test_docstring_examples_run(name):
    res, report = _run(name)
    assert res.failed == 0, report


def test_there_are_examples_to_run():
    """The parametrised test above cannot pass by finding nothing: the known examples are found."""
    assert sum(_run(n)[0].attempted for n in MODULES) >= 3
    assert _run("structcolor.precompute.units")[0].attempted >= 2
