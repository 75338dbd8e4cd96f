"""One small twin site per test session (coarse parking world + a fast reconstruction)."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent))

from sites import build_site  # noqa: E402


@pytest.fixture(scope="session")
def teach_site(tmp_path_factory) -> Path:
    """SITE with truth (markers 1 m left of the default route) and recon; see sites.py."""
    return build_site(tmp_path_factory.mktemp("teach") / "site")
