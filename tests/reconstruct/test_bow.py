"""The nadir-bow self-check: a model bent into a dome or a bowl leans its nadir cameras
radially; the fitted lean gives the bow (seeded synthetic blocks)."""

from __future__ import annotations

import numpy as np
import pytest

from virtr.reconstruct.bow import MIN_PHOTOS, nadir_bow
from virtr.reconstruct.selfcheck import BOW_FAIL_M, BOW_WARN_M, _grade


def _block(k_per_m: float, jitter_deg: float = 0.0, seed: int = 0, n: int = 9, half_m=60.0):
    """(N, 3) centres of a nadir grid at 20 m and (N, 3) unit directions leaning k r."""
    rng = np.random.default_rng(seed)
    g = np.linspace(-half_m, half_m, n)
    xy = np.stack(np.meshgrid(g, g), -1).reshape(-1, 2)
    c = np.c_[xy, np.full(len(xy), 20.0)]
    lean = k_per_m * (xy - xy.mean(axis=0)) + np.radians(jitter_deg) * rng.normal(size=xy.shape)
    d = np.c_[lean, -np.ones(len(xy))]
    return c, d / np.linalg.norm(d, axis=1, keepdims=True)


@pytest.mark.parametrize("k", [-2e-3, -1e-4, 3e-4, 1e-3])
def test_the_bow_is_read_from_the_lean(k):
    c, d = _block(k)
    b = nadir_bow(c, d)
    assert b.photos == 81
    # the lean is a direction's horizontal part, sin(k r): 1.4 % short at k r = 0.17 rad
    assert b.slope_per_m == pytest.approx(k, rel=0.02)
    assert b.bow_m == pytest.approx(b.slope_per_m * b.radius_m**2 / 2, rel=1e-9)
    assert np.sign(b.bow_m) == np.sign(k)


def test_a_gimbals_jitter_leaves_a_straight_block_unbowed():
    # 0.2 deg of random lean per photo (the twin's nadir cameras: 0.19 deg from the truth)
    b = nadir_bow(*_block(0.0, jitter_deg=0.2, seed=3))
    assert abs(b.bow_m) < BOW_WARN_M / 2
    assert _grade("nadir_bow", abs(b.bow_m), BOW_WARN_M, BOW_FAIL_M, "m", "").status == "pass"
    # a bow of 0.8 m over the block's radius fails through the same jitter
    R = nadir_bow(*_block(0.0)).radius_m
    bent = nadir_bow(*_block(2 * 0.8 / R**2, jitter_deg=0.2, seed=3))
    assert bent.bow_m == pytest.approx(0.8, abs=0.05)
    assert _grade("nadir_bow", bent.bow_m, BOW_WARN_M, BOW_FAIL_M, "m", "").status == "fail"


def test_only_photos_with_a_nadir_gimbal_pitch_count():
    c, d = _block(5e-4)
    pitch = np.full(len(c), -90.0)
    pitch[:20] = -45.0  # oblique by the gimbal: left out
    pitch[20:30] = np.nan  # no XMP: left out (no stabilised gimbal to hold it vertical)
    b = nadir_bow(c, d, pitch)
    assert b.photos == len(c) - 30
    assert b.slope_per_m == pytest.approx(5e-4, rel=0.01)
    assert nadir_bow(c, d, np.full(len(c), np.nan)) is None


def test_too_few_photos_or_too_small_a_block_is_not_judged():
    c, d = _block(1e-3, n=3)  # 9 photos
    assert len(c) < MIN_PHOTOS and nadir_bow(c, d) is None
    c, d = _block(1e-3, half_m=10.0)  # a 20 m block
    assert nadir_bow(c, d) is None
