"""Test-wide set-up: the real data in ../shared/data (see tests/shared_data.py)."""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
