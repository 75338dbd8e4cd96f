"""LiDAR odometry: a synthetic drive, robustness to bad sweeps, the real BALM sequence."""

from __future__ import annotations

import numpy as np
import pytest
from datasets import have_balm, load_balm
from synthetic import box_room, raycast_sweep, synthetic_scene

from virtr.core import se3
from virtr.core.errors import InputError
from virtr.localize.odometry import LidarOdometry, OdometryConfig
from virtr.localize.preprocess import PreprocessConfig
from virtr.localize.registration import LTR_STAGES, IcpStage, RegistrationConfig

NO_BODY = PreprocessConfig(body_min_base_m=None, body_max_base_m=None, estimate_normals=False)


def relative_errors(T_est: np.ndarray, T_ref: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per-step relative pose errors: translation (m) and rotation (deg), (S - 1,) each."""
    d = se3.log(se3.relative(se3.relative(T_ref[:-1], T_ref[1:]),
                             se3.relative(T_est[:-1], T_est[1:])))  # fmt: skip
    return np.linalg.norm(d[:, :3], axis=1), np.degrees(np.linalg.norm(d[:, 3:], axis=1))


def test_synthetic_drive_with_deskew():
    """12 sweeps of a 32-beam LiDAR 0.6 m above base_link, driving at 1.5 m/s and turning at
    0.3 rad/s at 10 Hz, each sweep distorted by that motion."""
    scene = synthetic_scene(2)
    rng = np.random.default_rng(0)
    T_base_lidar = np.eye(4)
    T_base_lidar[:3, 3] = (0.2, 0.0, 0.6)
    twist = np.array([1.5, 0.0, 0.0, 0.0, 0.0, 0.3])
    twist_lidar = se3.log(se3.inverse(T_base_lidar) @ se3.exp(twist) @ T_base_lidar)
    T_map_base0 = np.eye(4)
    T_map_base0[2, 3] = 0.3
    odo = LidarOdometry(OdometryConfig(), T_base_lidar)
    est, ref = [], []
    for k in range(12):
        T_map_base = T_map_base0 @ se3.exp(twist * 0.1 * k)
        pts, tau = raycast_sweep(scene, T_map_base @ T_base_lidar, twist_lidar, rng, beams=32)
        out = odo.register_scan(pts.astype(np.float32), k * 100_000_000, tau.astype(np.float32))
        assert out.ok, out.reason
        assert out.cloud.num_points > 1000 and set(out.timing_s) >= {"preprocess", "total"}
        est.append(out.T_odom_base)
        ref.append(se3.relative(T_map_base0, T_map_base))
    # The first step compares undeskewed sweeps (no velocity yet); from then on mm-level.
    dt, dr = relative_errors(np.array(est[1:]), np.array(ref[1:]))
    assert dt.mean() < 0.004 and dt.max() < 0.01, dt
    assert dr.mean() < 0.05 and dr.max() < 0.15, dr
    assert np.allclose(odo.twist_base, twist, atol=(0.05, 0.05, 0.05, 0.01, 0.01, 0.01))


def room_sweep(T_room_lidar: np.ndarray, seed: int) -> np.ndarray:
    """Points of the box room in the lidar frame (a random 60 % of its samples)."""
    pts = box_room(seed=0)
    pts = pts[np.random.default_rng(seed).random(len(pts)) < 0.6]
    return (pts - T_room_lidar[:3, 3]) @ T_room_lidar[:3, :3]


@pytest.fixture()
def running():
    """An odometry that has registered 3 sweeps of the box room, moving +x at 1 m/s."""
    cfg = OdometryConfig(preprocess=NO_BODY)
    odo = LidarOdometry(cfg, np.eye(4))
    for k in range(3):
        out = odo.register_scan(room_sweep(se3.exp(np.r_[0.1 * k, 0, 1, 0, 0, 0]), k), k * 10**8)
        assert out.ok, out.reason
    return odo


def assert_rejected(odo, out, words: str, stamp_ns: int | None = None) -> None:
    assert not out.ok and words in out.reason, out.reason
    if stamp_ns is not None:
        assert np.allclose(out.T_odom_base, odo.predict(stamp_ns))


def test_bad_sweeps_are_rejected_without_touching_the_map(running):
    odo = running
    n_map, target = odo.map.num_points, odo.map.target()
    T_last, twist = odo.T_odom_base, odo.twist_base
    stamp = 3 * 10**8

    assert_rejected(odo, odo.register_scan(np.zeros((0, 3)), stamp), "empty", stamp)
    nan = np.full((5000, 3), np.nan)
    out = odo.register_scan(nan, stamp + 10**6)
    assert_rejected(odo, out, "only 0 points", stamp + 10**6)
    assert out.num_nonfinite == 5000
    out = odo.register_scan(room_sweep(np.eye(4), 9), stamp + 10**6)  # same stamp again
    assert_rejected(odo, out, "duplicate or backwards")
    out = odo.register_scan(room_sweep(np.eye(4), 9), 10**8)  # backwards
    assert_rejected(odo, out, "duplicate or backwards")
    blob = np.random.default_rng(1).normal(0.0, 3.0, (20000, 3))  # no planes anywhere
    out = odo.register_scan(blob, stamp + 2 * 10**6)
    assert_rejected(odo, out, "registration", stamp + 2 * 10**6)
    assert out.registration is not None and out.cloud is not None
    # None of it reached the map or the motion model.
    assert odo.map.num_points == n_map and odo.map.target() is target
    assert np.allclose(odo.T_odom_base, T_last) and np.allclose(odo.twist_base, twist)

    # A good sweep afterwards is registered (0.3 s after the last accepted one).
    out = odo.register_scan(room_sweep(se3.exp(np.r_[0.5, 0, 1, 0, 0, 0]), 10), 5 * 10**8)
    assert out.ok, out.reason
    assert abs(out.T_odom_base[0, 3] - 0.5) < 0.01


def test_a_gap_in_the_sweeps_is_reported_then_the_odometry_goes_on(running):
    odo = running
    n_map = odo.map.num_points
    stamp = 2 * 10**8 + 5 * 10**8  # 0.5 s after the last sweep: 5 periods
    out = odo.register_scan(room_sweep(se3.exp(np.r_[0.7, 0, 1, 0, 0, 0]), 11), stamp)
    assert_rejected(odo, out, "gap", stamp)
    assert odo.map.num_points == n_map
    out = odo.register_scan(room_sweep(se3.exp(np.r_[0.8, 0, 1, 0, 0, 0]), 12), stamp + 10**8)
    assert out.ok, out.reason
    assert abs(out.T_odom_base[0, 3] - 0.8) < 0.01


def test_nonfinite_returns_are_dropped_and_counted(running):
    pts = room_sweep(se3.exp(np.r_[0.3, 0, 1, 0, 0, 0]), 13)
    pts[::50] = np.inf
    out = running.register_scan(pts, 3 * 10**8)
    assert out.ok and out.num_nonfinite == len(pts[::50])


def test_wrong_shapes_raise(running):
    with pytest.raises(InputError):
        running.register_scan(np.zeros((10, 4)), 4 * 10**8)
    with pytest.raises(InputError):
        running.register_scan(np.zeros((10, 3)), 4 * 10**8, np.zeros(3))


# -- the real BALM sequence -----------------------------------------------------------------


@pytest.mark.skipif(not have_balm(), reason="BALM scans not in ../shared/data")
def test_balm_real_sequence_against_its_reference_poses():
    """40 real scans at 2 Hz of a hand-held spinning LiDAR (0.1-0.8 m and up to 40 deg between
    scans, the turn rate flipping sign): the constant-velocity prior alone is often worse than
    no motion, so a coarse first ICP stage (3 m pairing) is added and the fallback priors are
    on. The reference is a LiDAR-inertial odometry (cm-level itself).

    Measured: per-scan relative error 6 mm mean / 13 mm max, 0.05 / 0.17 deg; 3 cm (0.2 %) and
    0.15 deg after the 17.3 m. Tolerances: about twice that.
    """
    seq = load_balm()
    stages = (IcpStage(10, 3.0, 3.0, 2.0),) + LTR_STAGES
    cfg = OdometryConfig(
        preprocess=NO_BODY, registration=RegistrationConfig(stages=stages), scan_period_s=0.5
    )
    odo = LidarOdometry(cfg, np.eye(4))  # the scans are in the lidar frame
    est = []
    for pts, stamp in zip(seq.scans_lidar_m, seq.stamps_ns, strict=True):
        out = odo.register_scan(pts, int(stamp))
        assert out.ok, out.reason
        est.append(out.T_odom_base)
    est = np.array(est)
    ref = se3.relative(seq.T_world_lidar[0], seq.T_world_lidar)
    dt, dr = relative_errors(est, ref)
    assert dt.mean() < 0.012 and dt.max() < 0.03, (dt.mean(), dt.max())
    assert dr.mean() < 0.12 and dr.max() < 0.4, (dr.mean(), dr.max())
    distance = np.linalg.norm(np.diff(ref[:, :3, 3], axis=0), axis=1).sum()
    end = se3.log(se3.relative(ref[-1], est[-1]))
    assert np.linalg.norm(end[:3]) < 0.005 * distance
    assert np.degrees(np.linalg.norm(end[3:])) < 0.5


@pytest.mark.skipif(not have_balm(), reason="BALM scans not in ../shared/data")
def test_balm_with_the_plain_ltr_schedule_never_accepts_a_wrong_pose():
    """Without the coarse stage some 2 Hz swings (up to 40 deg) leave the ICP's basin: those
    sweeps must come back ok=False (the rmse / inlier checks catch the wrong minima), and
    every accepted one must be right. Measured: 39 of 40 accepted, all within 1.5 cm."""
    seq = load_balm()
    odo = LidarOdometry(OdometryConfig(preprocess=NO_BODY, scan_period_s=0.5), np.eye(4))
    ref = se3.relative(seq.T_world_lidar[0], seq.T_world_lidar)
    last_ok = None
    accepted = 0
    for k, (pts, stamp) in enumerate(zip(seq.scans_lidar_m, seq.stamps_ns, strict=True)):
        out = odo.register_scan(pts, int(stamp))
        if not out.ok:
            assert "registration not accepted" in out.reason, out.reason
            continue
        accepted += 1
        if last_ok is not None:
            j, T_j = last_ok
            e = se3.log(
                se3.relative(se3.relative(ref[j], ref[k]), se3.relative(T_j, out.T_odom_base))
            )
            assert np.linalg.norm(e[:3]) < 0.05 and np.degrees(np.linalg.norm(e[3:])) < 1.0, k
        last_ok = (k, out.T_odom_base)
    assert accepted >= 35
