"""Deformation-aware registration: strain with the pose, priors, covariances, summaries."""

from __future__ import annotations

import math

import numpy as np
import pytest

from virtr.core import se3
from virtr.core.errors import ConfigError
from virtr.localize.deformation import (
    DeformationConfig,
    StrainFilter,
    StrainPrior,
    band_coverage,
    bend_inflation,
    bend_matrix,
    bend_offsets,
    heading_offset_rad,
    rotate_strain,
    strain_matrix,
    strain_step,
    strain_stretches,
    with_bend_prior,
)
from virtr.localize.preprocess import transform_points
from virtr.localize.registration import (
    RegistrationConfig,
    RegistrationPrior,
    make_target,
    register,
)


def _street(seed: int = 0) -> np.ndarray:
    """(N, 3) a seeded street scene in the world frame: ground, facades, cars, poles."""
    rng = np.random.default_rng(seed)
    g = np.mgrid[-30:30:0.5, -30:30:0.5].reshape(2, -1).T
    parts = [np.column_stack([g, np.zeros(len(g))])]
    for x0, y0, lx, ly in [(-25, 8, 30, 0), (5, 10, 20, 0), (-20, -9, 25, 0), (12, -12, 0, 10)]:
        t = np.linspace(0, 1, int(max(lx, ly) / 0.3))
        z = np.arange(0.0, 4.0, 0.3)
        xx = (x0 + t * lx)[:, None] + 0 * z
        yy = (y0 + t * ly)[:, None] + 0 * z
        parts.append(np.column_stack([xx.ravel(), yy.ravel(), (0 * t[:, None] + z).ravel()]))
    for cx, cy in rng.uniform([-25, -6], [25, 6], size=(8, 2)):  # cars: boxes 4 x 1.8 x 1.5
        u = np.mgrid[0:4:0.3, 0:1.5:0.3].reshape(2, -1).T
        for side in (0.0, 1.8):
            parts.append(np.column_stack([cx + u[:, 0], cy + side + 0 * u[:, 0], u[:, 1]]))
        v = np.mgrid[0:1.8:0.3, 0:1.5:0.3].reshape(2, -1).T
        for end in (0.0, 4.0):
            parts.append(np.column_stack([cx + end + 0 * v[:, 0], cy + v[:, 0], v[:, 1]]))
    for px, py in rng.uniform(-20, 20, size=(10, 2)):  # poles
        a = np.linspace(0, 2 * np.pi, 12, endpoint=False)
        z = np.arange(0, 5, 0.3)
        parts.append(
            np.column_stack(
                [
                    np.repeat(px + 0.15 * np.cos(a), len(z)),
                    np.repeat(py + 0.15 * np.sin(a), len(z)),
                    np.tile(z, len(a)),
                ]
            )
        )
    return np.concatenate(parts)


def _distorted_case(f, scan_range_m: float, noise_m: float, seed: int = 0):
    """A metric scan (base frame, within ``scan_range_m``, noise ``noise_m``) at a robot pose
    in :func:`_street`, the submap target of the world distorted by ``f`` ((N, 3) -> (N, 3),
    world to map), the true pose and where ``f`` puts the robot in the map."""
    world = _street(seed)
    T_world_base = se3.pose_from_xyz_yaw(2.0, -1.0, 0.0, 0.3)
    local = transform_points(se3.inverse(T_world_base), world)
    scan = local[np.linalg.norm(local[:, :2], axis=1) < scan_range_m]
    scan = scan + np.random.default_rng(seed + 1).normal(0, noise_m, scan.shape)
    return scan, make_target(f(world)), T_world_base, f(T_world_base[:3, 3][None])[0]


def _strained_case(E: np.ndarray, seed: int = 0):
    """A metric scan at a robot pose and a map stretched by E about a far centre."""
    centre = np.array([-20.0, 15.0, 0.0])

    def f(p: np.ndarray) -> np.ndarray:
        return centre + (p - centre) @ (np.eye(3) + E).T

    return _distorted_case(f, scan_range_m=25.0, noise_m=0.01, seed=seed)


E_TRUE = strain_matrix([0.02, -0.015, 0.008, 0.0, 0.0])


def test_strain_with_the_pose_removes_the_lever_arm_error() -> None:
    scan, target, T0, robot_map = _strained_case(E_TRUE)
    cfg = RegistrationConfig(max_source_points=3000)
    rigid = register(scan, target, T0, cfg)
    prior = RegistrationPrior(strain=StrainPrior(np.zeros(5), np.eye(5) / 0.05**2))
    de = register(scan, target, T0, cfg, prior=prior)
    err_rigid = np.linalg.norm(rigid.T_target_source[:2, 3] - robot_map[:2])
    err_de = np.linalg.norm(de.T_target_source[:2, 3] - robot_map[:2])
    assert err_rigid > 0.08  # a 2 % strain over ~20 m of lever arm
    assert err_de < 0.015
    # the strain is found in the target (map) frame, to a few tenths of a per cent
    np.testing.assert_allclose(de.strain[:3], [0.02, -0.015, 0.008], atol=0.003)
    assert de.covariance.shape == (11, 11) and de.covariance_robust.shape == (6, 6)
    assert np.all(np.diag(de.covariance) > 0)


def test_rigid_map_gives_zero_strain_and_same_pose() -> None:
    scan, target, T0, robot_map = _strained_case(np.zeros((3, 3)))
    cfg = RegistrationConfig(max_source_points=2000)
    prior = RegistrationPrior(strain=StrainPrior(np.zeros(5), np.eye(5) / 0.03**2))
    de = register(scan, target, T0, cfg, prior=prior)
    assert np.abs(de.strain).max() < 1e-3
    assert np.linalg.norm(de.T_target_source[:3, 3] - robot_map) < 0.01


def test_pose_prior_is_weighed_against_the_scan() -> None:
    g = np.mgrid[-5:5:0.25, -5:5:0.25].reshape(2, -1).T
    floor = np.c_[g, 0 * g[:, 0]]
    wall = np.c_[g[:, :1], 0 * g[:, 0] + 5, g[:, 1:] + 5]
    room = np.concatenate([floor, wall, wall[:, [1, 0, 2]]])
    target = make_target(room)
    T = np.eye(4)
    T[:3, 3] = (0.2, -0.1, 0.05)
    cfg = RegistrationConfig()
    free = register(room - T[:3, 3], target, np.eye(4), cfg, prior=RegistrationPrior())
    strong = register(room - T[:3, 3], target, np.eye(4), cfg, RegistrationPrior(np.eye(6) * 1e8))
    mid = register(room - T[:3, 3], target, np.eye(4), cfg, RegistrationPrior(np.eye(6) * 1e4))
    np.testing.assert_allclose(free.T_target_source[:3, 3], T[:3, 3], atol=1e-3)
    assert np.abs(strong.T_target_source[:3, 3]).max() < 1e-3  # the prior wins
    d = mid.T_target_source[:3, 3]
    assert 0.01 < np.linalg.norm(d) < np.linalg.norm(T[:3, 3]) - 0.01  # in between
    # the posterior is tighter than the scan alone
    assert strong.covariance[0, 0] < free.covariance[0, 0]


def test_priors_refuse_small_gicp_engines_and_bad_values() -> None:
    pts = np.random.default_rng(0).normal(size=(200, 3))
    with pytest.raises(ConfigError, match="point_to_plane"):
        register(
            pts,
            make_target(pts),
            np.eye(4),
            RegistrationConfig(engine="gicp"),
            prior=RegistrationPrior(),
        )
    with pytest.raises(ConfigError):
        RegistrationPrior(residual_sigma_m=0.0)
    with pytest.raises(ConfigError):
        DeformationConfig(correlation_length_m=-1.0)
    with pytest.raises(ConfigError):
        RegistrationConfig(distance_scale_m=0.0)


def test_rotate_strain_matches_the_tensor_rotation() -> None:
    e_b = np.array([0.01, -0.02, 0.005, 0.003, -0.004])
    for yaw in (0.0, 0.4, -2.0, math.pi / 2):
        c, s = math.cos(yaw), math.sin(yaw)
        R = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])
        E_a = R @ strain_matrix(e_b) @ R.T
        e_a = rotate_strain(yaw) @ e_b
        np.testing.assert_allclose(strain_matrix(e_a), E_a, atol=1e-12)
        np.testing.assert_allclose(rotate_strain(-yaw) @ e_a, e_b, atol=1e-12)


def test_strain_filter_decays_to_its_stationary_prior() -> None:
    f = StrainFilter(DeformationConfig(strain_sigma=0.03, correlation_length_m=50.0))
    f.update(np.eye(4), np.array([0.02, 0, 0, 0, 0]), np.eye(5) * 1e-8)
    p = f.prior_in(np.eye(4), travelled_m=50.0)
    assert p.mean[0] == pytest.approx(0.02 * math.exp(-1.0), rel=1e-9)
    var = np.linalg.inv(p.information)[0, 0]
    assert var == pytest.approx(1e-8 * math.exp(-2) + (1 - math.exp(-2)) * 0.03**2, rel=1e-6)
    # in a submap frame turned by 90 degrees exx becomes eyy
    p90 = f.prior_in(se3.pose_from_xyz_yaw(0, 0, 0, math.pi / 2), travelled_m=0.0)
    assert p90.mean[1] == pytest.approx(p.mean[0], abs=1e-12)


def test_heading_offset_follows_the_shear() -> None:
    T = np.eye(4)
    assert heading_offset_rad(T, np.array([0.01, 0.0, 0.02, 0, 0])) == pytest.approx(
        math.atan2(0.02, 1.01), abs=1e-12
    )
    assert heading_offset_rad(T, np.zeros(5)) == 0.0


def test_strain_stretches_and_band_coverage() -> None:
    s = np.linspace(0, 49.9, 500)
    e = np.zeros((500, 5))
    e[s >= 25, 0] = e[s >= 25, 1] = 0.01
    rows = strain_stretches(s, e, 25.0)
    assert [r["from_m"] for r in rows] == [0.0, 25.0]
    assert rows[0]["scale"] == pytest.approx(1.0) and rows[1]["scale"] == pytest.approx(1.01)
    true = np.array([0.0, 0.1, 0.2, 0.3])
    est = np.zeros(4)
    sig = np.array([np.nan, 0.1, 0.1, 0.1])  # 1.96 sigma = 0.196: covers 0.1 only
    assert band_coverage(true, est, sig) == pytest.approx(1 / 3)
    assert band_coverage(true, est, np.full(4, np.nan)) is None


def test_adjoint_moves_a_perturbation_across_a_pose() -> None:
    T = se3.exp(np.array([0.3, -0.2, 0.1, 0.2, 0.1, -0.3]))
    xi = np.array([0.01, 0.02, -0.01, 0.005, -0.003, 0.002])
    np.testing.assert_allclose(T @ se3.exp(xi), se3.exp(se3.adjoint(T) @ xi) @ T, atol=1e-12)


def test_curvature_is_the_strains_change_along_the_route() -> None:
    f = StrainFilter(DeformationConfig(curvature_window_m=20.0))
    assert f.curvature_per_m == 0.0
    for k in range(400):  # 40 m at 0.1 m, exx growing by 0.05 % per metre
        f.prior_in(np.eye(4), travelled_m=0.1)
        f.update(np.eye(4), np.array([5e-4 * 0.1 * k, 0, 0, 0, 0]), np.eye(5) * 1e-8)
    assert f.curvature_per_m == pytest.approx(5e-4, rel=0.02)


def test_strain_step_stretches_dead_reckoning_in_the_trunk_frame() -> None:
    step = se3.pose_from_xyz_yaw(1.0, 0.0, 0.0, 0.1)
    E = strain_matrix(np.array([0.04, 0.0, 0.0, 0.0, 0.0]))  # the map 4 % longer along x
    out = strain_step(np.eye(4), step, E)
    np.testing.assert_allclose(out[:3, 3], [1.04, 0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(out[:3, :3], step[:3, :3], atol=1e-12)  # heading untouched
    # a robot heading along the trunk's y: its forward metre is not stretched by exx
    turned = strain_step(se3.pose_from_xyz_yaw(0, 0, 0, math.pi / 2), step, E)
    np.testing.assert_allclose(turned[:3, 3], [1.0, 0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(strain_step(np.eye(4), step, np.zeros((3, 3))), step, atol=0)


def test_the_prior_reverts_to_the_routes_common_strain() -> None:
    """A map 4 % too large everywhere: after 200 m of well-observed 4 % the prior, even
    long after the last look, is centred near 4 %, not on a metric map."""
    f = StrainFilter(DeformationConfig(strain_sigma=0.03, correlation_length_m=50.0))
    seen = np.array([0.04, 0.04, 0.0, 0.0, 0.0])
    for _ in range(2000):  # 200 m at 0.1 m
        f.prior_in(np.eye(4), travelled_m=0.1)
        f.update(np.eye(4), seen, np.eye(5) * 1e-6)
    np.testing.assert_allclose(f.global_map[:2], [0.04, 0.04], atol=0.004)
    p = f.prior_in(np.eye(4), travelled_m=1000.0)
    np.testing.assert_allclose(p.mean[:2], f.global_map[:2], atol=1e-9)
    off = StrainFilter(DeformationConfig(global_sigma=0.0))
    off.prior_in(np.eye(4), travelled_m=0.1)
    off.update(np.eye(4), seen, np.eye(5) * 1e-6)
    assert np.all(off.global_map == 0.0)
    assert np.allclose(off.prior_in(np.eye(4), travelled_m=1000.0).mean, 0.0, atol=1e-9)


@pytest.mark.parametrize(("spread", "expect"), [(0.0, 0.003), (0.02, 0.02)])
def test_the_local_spread_is_learnt_from_the_route(spread: float, expect: float) -> None:
    """A nearly metric map tightens the strain prior to its floor; strains spread by 2 %
    about the common one give a prior of about 2 %."""
    rng = np.random.default_rng(3)
    f = StrainFilter(DeformationConfig(strain_sigma=0.03, adapt_length_m=100.0))
    for _ in range(40):  # 400 m: one independent look per 10 m
        f.prior_in(np.eye(4), travelled_m=10.0)
        f.update(np.eye(4), rng.normal(0.0, spread, 5) if spread else np.zeros(5), np.eye(5) * 1e-8)
    np.testing.assert_allclose(f.sigma, expect, rtol=0.45)
    fixed = StrainFilter(DeformationConfig(adapt_length_m=None))
    fixed.prior_in(np.eye(4), travelled_m=10.0)
    fixed.update(np.eye(4), np.zeros(5), np.eye(5) * 1e-8)
    assert np.all(fixed.sigma == 0.03)


def _bent_case(phase_rad: float):
    """A metric scan and a map bent by a 50 m-wavelength sideways drift of 0.25 m (the kind a
    drone reconstruction shows: not one strain over a 40 m scan)."""
    u = np.array([0.6, 0.8])

    def f(p: np.ndarray) -> np.ndarray:
        a = 2 * np.pi * (p[:, :2] @ u) / 50.0 + phase_rad
        return p + np.outer(np.sin(a), [0.0, 0.25, 0.0])

    return _distorted_case(f, scan_range_m=40.0, noise_m=0.02)


def test_the_deformable_chain_weighs_near_features_on_a_bent_map() -> None:
    from virtr.localize.chain import ChainConfig, registration_for

    weighted = registration_for(ChainConfig())
    assert weighted.distance_scale_m == DeformationConfig().range_scale_m == 16.0
    unweighted = registration_for(ChainConfig(deformation=DeformationConfig(range_scale_m=None)))
    assert unweighted.distance_scale_m is None
    prior = RegistrationPrior(strain=StrainPrior(np.zeros(5), np.eye(5) / 0.03**2))
    errors = {"weighted": [], "unweighted": []}
    for phase in np.linspace(0, 2 * np.pi, 6, endpoint=False):
        scan, target, T0, robot_map = _bent_case(phase)
        for name, reg in (("weighted", weighted), ("unweighted", unweighted)):
            res = register(scan, target, T0, reg, prior=prior)
            errors[name].append(np.linalg.norm(res.T_target_source[:2, 3] - robot_map[:2]))
    rms = {k: math.sqrt(np.mean(np.square(v))) for k, v in errors.items()}
    # the far features' misfit pulls an unweighted fit ~12 cm off; near ones pull it less
    assert rms["unweighted"] > 0.09
    assert rms["weighted"] < 0.88 * rms["unweighted"]


def test_range_weighting_only_where_the_strain_is_estimated() -> None:
    from virtr.localize.chain import ChainConfig, registration_for, rigid_chain

    assert registration_for(ChainConfig(deformation=None)).distance_scale_m is None
    assert registration_for(rigid_chain()).distance_scale_m is None
    own = ChainConfig(registration=RegistrationConfig(distance_scale_m=8.0))
    assert registration_for(own).distance_scale_m == 8.0  # the registration's own wins
    with pytest.raises(ConfigError, match="range_scale_m"):
        DeformationConfig(range_scale_m=0.0)


def test_curvature_terms_follow_a_bent_map_that_one_strain_cannot() -> None:
    """A map bent quadratically about the robot: the strain-only fit is pulled ~20 cm off,
    the fit with the six curvature terms recovers the pose and the bend."""
    K_true = np.array([[0.002, -0.001, 0.0015], [-0.0015, 0.002, 0.001]])  # 1 / m
    robot_world = np.array([2.0, -1.0, 0.0])  # _distorted_case's robot position

    def f(p: np.ndarray) -> np.ndarray:
        out = p.copy()
        out[:, :2] += bend_offsets(K_true, p - robot_world)
        return out

    scan, target, T0, robot_map = _distorted_case(f, scan_range_m=30.0, noise_m=0.005)
    cfg = RegistrationConfig(max_source_points=3000)
    strain_only = StrainPrior(np.zeros(5), np.eye(5) / 0.03**2)
    bent = with_bend_prior(strain_only, 0.01)
    assert bent.mean.shape == (11,) and bent.information.shape == (11, 11)
    flat = register(scan, target, T0, cfg, prior=RegistrationPrior(strain=strain_only))
    de = register(scan, target, T0, cfg, prior=RegistrationPrior(strain=bent))
    assert np.linalg.norm(flat.T_target_source[:2, 3] - robot_map[:2]) > 0.10
    assert np.linalg.norm(de.T_target_source[:2, 3] - robot_map[:2]) < 0.01
    np.testing.assert_allclose(bend_matrix(de.strain), K_true, atol=2e-4)
    assert de.strain.shape == (11,) and de.covariance.shape == (17, 17)
    with pytest.raises(ConfigError, match="curvature_sigma_per_m"):
        DeformationConfig(curvature_sigma_per_m=-1.0)


def test_bend_inflation_grows_when_only_far_features_pin_the_pose() -> None:
    scan, target, T0, _ = _bent_case(0.0)
    prior = RegistrationPrior(
        strain=with_bend_prior(StrainPrior(np.zeros(5), np.eye(5) / 0.03**2), 0.002)
    )
    reg = RegistrationConfig(max_source_points=2000)
    near_and_far = register(scan, target, T0, reg, prior=prior)
    far = scan[np.hypot(scan[:, 0], scan[:, 1]) > 12.0]
    only_far = register(far, target, T0, reg, prior=prior)
    a, b = bend_inflation(near_and_far.covariance), bend_inflation(only_far.covariance)
    assert 1.0 <= a < b and b > 3.0, (a, b)
    with pytest.raises(ConfigError, match="curvature_max_inflation"):
        DeformationConfig(curvature_max_inflation=0.5)
