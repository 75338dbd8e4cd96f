"""The field fit on real LiDAR geometry: the BALM scans (../shared/data) bent by a known field.

Half the scans (every other one, at their reference poses) are the metric map; the other half,
thinned, bent by a known 1 % scale and a 0.15 m bend of 25 m wavelength and given 3 cm of
noise along their normals, stand for the reconstruction: real occlusions, real surfaces, real
LiDAR noise, a known answer.
"""

from __future__ import annotations

import numpy as np
import pytest

from repeat.balm_variants import have_balm, load_balm_scans
from virtr.correct.fit import FieldFitConfig, fit_field
from virtr.graph.cloud import estimate_normals, voxelize

WAVE = 2 * np.pi / 25.0

pytestmark = pytest.mark.skipif(not have_balm(), reason="no BALM scans in ../shared/data")


@pytest.fixture(scope="module")
def balm() -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    scans, T = load_balm_scans()

    def in_world(first: int) -> np.ndarray:
        return np.concatenate(
            [
                scans[k].points_lidar_m.astype(np.float64) @ T[k, :3, :3].T + T[k, :3, 3]
                for k in range(first, len(scans), 2)
            ]
        )

    source = voxelize(in_world(0), 0.3)
    target = voxelize(in_world(1), 0.2)
    centre = target.mean(axis=0)
    normals = estimate_normals(target, 20)
    rng = np.random.default_rng(0)
    bent = target + _bend(target, centre) + normals * rng.normal(0.0, 0.03, (len(target), 1))
    return source, bent, normals, T[:, :3, 3], centre


def _bend(p: np.ndarray, centre: np.ndarray) -> np.ndarray:
    """(P, 3) the known displacement: a 1 % scale about ``centre`` plus a 25 m bend."""
    q = p - centre
    return np.column_stack(
        [
            0.01 * q[:, 0] + 0.15 * np.sin(WAVE * p[:, 1] + 0.3),
            0.01 * q[:, 1] + 0.15 * np.sin(WAVE * p[:, 0] + 1.0),
            0.05 * np.sin(WAVE * (p[:, 0] + p[:, 1])),
        ]
    )


def test_the_field_recovers_a_known_bend_of_real_scans(balm) -> None:
    source, target, normals, path, centre = balm
    truth = _bend(path, centre)[:, :2]
    moved = np.sqrt(np.mean(np.sum(truth**2, axis=1)))  # what the bend moves the path by
    assert moved == pytest.approx(0.205, abs=0.01)
    # unheld and fine: the sharp bend followed to a few cm where the scans see structure
    fit = fit_field(source, target, normals, FieldFitConfig(spacing_m=5.0, strain_sigma=None))
    err = np.linalg.norm(fit.field.displacement(path)[:, :2] - truth, axis=1)
    assert np.sqrt(np.mean(err**2)) < 0.03 and err.max() < 0.05
    assert fit.inlier_fraction > 0.9 and fit.residual_rms_m < 0.06
    # the defaults hold local strain to 0.5 %: this 3.8 % bend is followed only in part
    fit = fit_field(source, target, normals)
    err = np.linalg.norm(fit.field.displacement(path)[:, :2] - truth, axis=1)
    assert np.sqrt(np.mean(err**2)) < 0.5 * moved
