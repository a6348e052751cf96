"""The docstring examples run: every module of the package is collected and none fails."""

import doctest
import importlib
import pkgutil

import softventricle


def _modules():
    for info in pkgutil.walk_packages(softventricle.__path__, prefix="softventricle."):
        if ".tests" in info.name:
            continue
        yield importlib.import_module(info.name)


def test_every_docstring_example_passes():
    failed, attempted, where = 0, 0, []
    for module in _modules():
        result = doctest.testmod(module, optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
        failed += result.failed
        attempted += result.attempted
        if result.failed:
            where.append(module.__name__)
    assert failed == 0, f"doctests failed in {where}"
    assert attempted > 0
