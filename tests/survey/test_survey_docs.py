"""The examples in the survey's and the camera model's docstrings run as written."""

import doctest
import importlib

import pytest

MODULES = [
    "virtr.survey.realism",
    "virtr.survey.attitude",
    "virtr.survey.gnss",
    "virtr.survey.photo",
    "virtr.survey.xmp",
    "virtr.survey.drone",
    "virtr.survey.render",
    "virtr.survey.config",
    "virtr.sensors.camera",
]


@pytest.mark.parametrize("name", MODULES)
def test_docstring_examples(name):
    res = doctest.testmod(importlib.import_module(name), optionflags=doctest.NORMALIZE_WHITESPACE)
    assert res.attempted > 0 and res.failed == 0
