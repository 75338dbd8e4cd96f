"""Fitting the displacement field: a synthetic street bent by a known drift and scale."""

from __future__ import annotations

import numpy as np
import pytest

from virtr.core.errors import ConfigError, DataError
from virtr.correct.fit import FieldFitConfig, fit_field

WAVE = 2 * np.pi / 50.0


def _true_displacement(p: np.ndarray) -> np.ndarray:
    """A 1 % scale plus a bend of 50 m wavelength and 0.15 m amplitude, (P, 3) metres."""
    x, y = p[:, 0], p[:, 1]
    return np.column_stack(
        [
            0.01 * x + 0.15 * np.sin(WAVE * y + 0.4) + 0.1,
            0.01 * y + 0.15 * np.sin(WAVE * x + 1.1) - 0.05,
            0.01 * p[:, 2] + 0.1 * np.sin(WAVE * (x + y)),
        ]
    )


def _street(rng: np.random.Generator, step_m: float) -> tuple[np.ndarray, np.ndarray]:
    """(P, 3) points and (P, 3) normals of a 120 x 50 m street: ground, facades, cars."""
    pts, nrm = [], []
    g = np.mgrid[-60:60:step_m, -25:25:step_m].reshape(2, -1).T
    pts.append(np.column_stack([g, np.zeros(len(g))]))
    nrm.append(np.tile([0.0, 0.0, 1.0], (len(g), 1)))
    zs = np.arange(0.0, 6.0, step_m)
    xs = np.arange(-60.0, 60.0, step_m)
    for y0, ny in ((-22.0, 1.0), (22.0, -1.0)):  # facades along both sides, with gaps
        keep = (np.floor(xs / 15.0) % 3) != 1
        X, Z = np.meshgrid(xs[keep], zs)
        pts.append(np.column_stack([X.ravel(), np.full(X.size, y0), Z.ravel()]))
        nrm.append(np.tile([0.0, ny, 0.0], (X.size, 1)))
    for cx in np.arange(-50.0, 60.0, 8.0):  # parked cars: 4 x 2 m boxes on both sides
        cy = rng.choice([-1.0, 1.0]) * rng.uniform(5.0, 15.0)
        zs = np.arange(0.0, 1.5, step_m)
        for dx in (-2.0, 2.0):
            Y, Z = np.meshgrid(np.arange(cy - 1.0, cy + 1.0, step_m), zs)
            pts.append(np.column_stack([np.full(Y.size, cx + dx), Y.ravel(), Z.ravel()]))
            nrm.append(np.tile([np.sign(dx), 0.0, 0.0], (Y.size, 1)))
        for dy in (-1.0, 1.0):
            X, Z = np.meshgrid(np.arange(cx - 2.0, cx + 2.0, step_m), zs)
            pts.append(np.column_stack([X.ravel(), np.full(X.size, cy + dy), Z.ravel()]))
            nrm.append(np.tile([0.0, np.sign(dy), 0.0], (X.size, 1)))
    return np.concatenate(pts), np.concatenate(nrm)


@pytest.fixture(scope="module")
def street() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(0)
    source, _ = _street(rng, 0.4)
    source = source + rng.uniform(-0.1, 0.1, source.shape)  # other samples than the target's
    rng = np.random.default_rng(0)
    target, normals = _street(rng, 0.3)
    target = target + _true_displacement(target)
    target += normals * rng.normal(0.0, 0.03, (len(target), 1))  # map noise along the normal
    return source, target, normals


PATH = np.column_stack([np.linspace(-50, 50, 200), np.zeros(200), np.zeros(200)])
"""The taught path along the street's middle (x), metres."""


def test_the_field_recovers_a_bend_and_scale_along_the_street(street) -> None:
    source, target, normals = street
    fit = fit_field(source, target, normals)
    d_true, d_est = _true_displacement(PATH), fit.field.displacement(PATH)
    err_lateral = d_est[:, 1] - d_true[:, 1]  # the path runs along x
    uncorrected = np.sqrt(np.mean(d_true[:, 1] ** 2))  # the lateral displacement itself
    assert uncorrected == pytest.approx(0.117, abs=0.01)
    assert np.sqrt(np.mean(err_lateral**2)) < 0.5 * uncorrected
    assert np.abs(err_lateral).max() < 0.12
    assert np.sqrt(np.mean((d_est[:, 0] - d_true[:, 0]) ** 2)) < 0.05  # along the path
    assert fit.residual_rms_m < 0.07 and fit.inlier_fraction > 0.95
    assert 0.1 < fit.horizontal_fraction < 0.9
    assert fit.iterations[-1]["rms_m"] < fit.iterations[0]["rms_m"]  # the pairs tighten


def test_a_scale_error_alone_costs_the_strain_prior_nothing(street) -> None:
    source, target, normals = street
    target = (target - _true_displacement(target)) * 1.04 + [0.3, -0.2, 0.05]  # 4 %, shifted
    d_true = PATH * 0.04 + [0.3, -0.2, 0.05]
    # the street's ends move by 2.4 m, beyond the first pairing gate: searched from a guess
    # (in `virtr correct`, the first pass's localizations give it), here 0.5 % and 0.3 m off
    guess = np.array([[0.035, 0.0, 0.0], [0.0, 0.035, -0.5], [0.0, 0.0, 0.0]])
    fit = fit_field(source, target, normals, initial_affine=guess)
    d_est = fit.field.displacement(PATH)
    assert np.abs(d_est[:, :2] - d_true[:, :2]).max() < 0.02
    with pytest.raises(DataError, match="initial_affine"):
        fit_field(source, target, normals, initial_affine=np.eye(2))


def test_ground_alone_is_refused_as_unobservable() -> None:
    rng = np.random.default_rng(3)
    g = np.mgrid[-60:60:0.4, -25:25:0.4].reshape(2, -1).T
    ground = np.column_stack([g, 0.02 * rng.standard_normal(len(g))])  # an open field
    normals = np.tile([0.0, 0.0, 1.0], (len(ground), 1))
    with pytest.raises(DataError, match=r"0\.0 % of the paired points lie on structure"):
        fit_field(ground + rng.uniform(-0.1, 0.1, ground.shape) * [1, 1, 0], ground, normals)


def test_clouds_that_do_not_overlap_are_refused(street) -> None:
    source, target, normals = street
    with pytest.raises(DataError, match="do not overlap or are not aligned"):
        fit_field(source + [500.0, 0.0, 0.0], target, normals)
    with pytest.raises(DataError, match="needs >= 1000"):
        fit_field(source[:10], target, normals)


def test_bad_settings_are_refused() -> None:
    with pytest.raises(ConfigError, match="spacing_m"):
        FieldFitConfig(spacing_m=0.0)
    with pytest.raises(ConfigError, match="strain_sigma"):
        FieldFitConfig(strain_sigma=-0.1)
    with pytest.raises(ConfigError, match="gates_m"):
        FieldFitConfig(gates_m=())
