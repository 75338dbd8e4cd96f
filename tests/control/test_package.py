"""The control package's docstring examples run, and it respects the layer rule."""

import ast
import doctest
import importlib
from pathlib import Path

import pytest

import virtr.control

MODULES = ["mpc", "speed", "tracker", "supervisor"]


@pytest.mark.parametrize("name", MODULES)
def test_docstring_examples_run(name):
    module = importlib.import_module(f"virtr.control.{name}")
    result = doctest.testmod(module, optionflags=doctest.ELLIPSIS)
    assert result.failed == 0
    assert result.attempted > 0


def test_control_imports_only_core():
    allowed = ("virtr.core", "virtr.control")
    for file in Path(virtr.control.__file__).parent.glob("*.py"):
        for node in ast.walk(ast.parse(file.read_text())):
            names = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.module:
                names = [node.module]
            for n in names:
                if n.startswith("virtr"):
                    assert n.startswith(allowed), f"{file.name} imports {n}"
