"""Shared fixtures: coarse world configs keep the world tests fast."""

from __future__ import annotations

import pytest

from virtr.world import WorldConfig, build_world

COARSE = WorldConfig(
    ground_spacing_m=1.0, heightfield_resolution_m=0.25, facade_cell_m=1.5, object_cell_m=0.6,
    dome_cell_m=1.0, crown_subdivisions=1,
)  # fmt: skip


@pytest.fixture(scope="session")
def coarse() -> WorldConfig:
    """A coarse world config (1 m ground grid) for fast tests."""
    return COARSE


@pytest.fixture(scope="session")
def coarse_worlds() -> dict:
    """Coarse seed-0 worlds of every preset, built once per test session."""
    return {p: build_world(p, 0, COARSE) for p in ("parking", "dome", "campus", "grassy")}
