"""The examples in the docstrings of every pure module run and hold (docstrings are part of the spec)."""

import doctest
import importlib

import pytest
from test_pure_imports import pure_modules


@pytest.mark.parametrize("name", pure_modules())
def test_module_doctests(name):
    if name.endswith(".vdb"):
        from reader_samples import openvdb_or_skip

        openvdb_or_skip()
    module = importlib.import_module(name)
    result = doctest.testmod(module, optionflags=doctest.ELLIPSIS)
    assert result.failed == 0, f"{result.failed} of {result.attempted} examples failed in {name}"
