"""The examples in the docstrings run and print what they say (pypose style)."""

import doctest
import importlib

import pytest

MODULES = [
    "stats",
    "result",
    "pose_error",
    "sync",
    "lateral",
    "markers",
    "metrics",
    "trajectory_io",
    "tables",
    "plots",
    "report",
]


@pytest.mark.parametrize("name", MODULES)
def test_docstring_examples(name):
    mod = importlib.import_module(f"virtr.evaluate.{name}")
    res = doctest.testmod(mod, optionflags=doctest.NORMALIZE_WHITESPACE)
    assert res.attempted > 0 and res.failed == 0


def test_package_exports_resolve():
    import virtr.evaluate as ev

    for name in ev.__all__:
        assert getattr(ev, name) is not None
    with pytest.raises(AttributeError):
        ev.nothing_here  # noqa: B018


def test_no_evo_import_in_library_code():
    import pathlib

    src = pathlib.Path(importlib.import_module("virtr.evaluate").__file__).parent
    for f in src.glob("*.py"):
        text = f.read_text()
        assert "import evo" not in text and "from evo" not in text, f
