"""Fixtures of the evaluation tests: the real evo test trajectories and a seeded generator."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

from shared_data import SHARED_DATA

sys.path.insert(0, str(Path(__file__).parent))  # for evaluate_synth

EVO_DATA = SHARED_DATA / "trajectories" / "evo_test_data"


@pytest.fixture(scope="session")
def evo_data() -> Path:
    if not EVO_DATA.is_dir():
        pytest.skip(f"evo test data not found at {EVO_DATA}")
    return EVO_DATA


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(12345)
