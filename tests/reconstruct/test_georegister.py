"""Sim(3) georegistration alone (no images): exact recovery and robustness to GPS outliers."""

import numpy as np
import pytest

from virtr.core.errors import InputError
from virtr.core.se3 import so3_exp
from virtr.reconstruct import (
    apply_similarity,
    decompose_similarity,
    fit_sim3_ransac,
    similarity_matrix,
    umeyama_sim3,
)


def _known(seed: int):
    rng = np.random.default_rng(seed)
    src = rng.normal(scale=3.0, size=(20, 3))
    S = similarity_matrix(
        rng.uniform(5.0, 50.0), so3_exp(rng.normal(size=3)), rng.normal(scale=100.0, size=3)
    )
    return rng, src, S


@pytest.mark.parametrize("seed", range(5))
def test_umeyama_recovers_known_similarity(seed):
    _, src, S = _known(seed)
    S_est = umeyama_sim3(src, apply_similarity(S, src))
    assert np.allclose(S_est, S, atol=1e-6)
    s, R, _ = decompose_similarity(S_est)
    assert np.isclose(np.linalg.det(R), 1.0, atol=1e-9)
    assert np.isclose(s, decompose_similarity(S)[0], rtol=1e-9)


def test_ransac_recovers_similarity_despite_gps_outlier():
    rng, src, S = _known(7)
    dst = apply_similarity(S, src) + rng.normal(scale=0.5, size=src.shape)  # consumer GPS noise
    dst[3] += np.array([40.0, -25.0, 60.0])  # one bad GPS fix
    fit = fit_sim3_ransac(src, dst, inlier_threshold_m=5.0, seed=0)
    assert not fit.inliers[3] and fit.inliers.sum() == len(src) - 1
    assert fit.residuals_m[3] > 50.0
    assert np.sqrt(np.mean(fit.residuals_m[fit.inliers] ** 2)) < 1.0
    assert np.isclose(fit.scale, decompose_similarity(S)[0], rtol=0.02)
    # the outlier-free least-squares fit would be far worse
    naive = umeyama_sim3(src, dst)
    assert np.abs(naive - S).max() > np.abs(fit.S_dst_src - S).max()


def test_ransac_exact_without_noise_is_deterministic():
    _, src, S = _known(3)
    a = fit_sim3_ransac(src, apply_similarity(S, src), 0.01, seed=1)
    b = fit_sim3_ransac(src, apply_similarity(S, src), 0.01, seed=2)
    assert np.allclose(a.S_dst_src, S, atol=1e-6) and np.allclose(a.S_dst_src, b.S_dst_src)


def test_collinear_points_are_refused_with_advice():
    src = np.c_[np.arange(5.0), np.zeros(5), np.zeros(5)]
    with pytest.raises(InputError, match="collinear"):
        umeyama_sim3(src, src * 2)
