"""A small twin site with marks for the UI tests (the teach tests' site, ~2 s)."""

from __future__ import annotations

import shutil
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parents[1] / "teach"))

from sites import build_site  # noqa: E402


@pytest.fixture(scope="session")
def ui_site_template(tmp_path_factory) -> Path:
    """SITE with truth (marks 1 m left of the default route) and a recon without a mesh."""
    return build_site(tmp_path_factory.mktemp("ui") / "site")


@pytest.fixture
def ui_site(ui_site_template, tmp_path) -> Path:
    """A private copy of the site (routes written by one test stay there)."""
    dst = tmp_path / "site"
    shutil.copytree(ui_site_template, dst)
    return dst
