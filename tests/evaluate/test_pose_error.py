"""APE / RPE / alignment / association on seeded synthetic trajectories."""

import numpy as np
import pytest

from virtr.core import se3
from virtr.core.errors import InputError
from virtr.evaluate.pose_error import align_trajectory, ape, rpe, rpe_pairs
from virtr.evaluate.sync import associate_by_time


def random_walk(rng: np.random.Generator, n: int = 200) -> np.ndarray:
    steps = np.column_stack(
        [rng.normal(0.5, 0.05, n), rng.normal(0, 0.05, (n, 2)), rng.normal(0, 0.05, (n, 3))]
    )
    T = [np.eye(4)]
    for xi in steps[1:]:
        T.append(T[-1] @ se3.exp(xi))
    return np.stack(T)


def test_ape_known_offset_and_rotation(rng):
    T_ref = random_walk(rng)
    T_est = T_ref.copy()
    T_est[:, :3, 3] += [0.0, 0.3, 0.4]
    r = ape(T_ref, T_est)
    np.testing.assert_allclose(r.error, 0.5, atol=1e-12)
    assert r.unit == "m" and r.metric == "ape"
    # A constant body-frame rotation error of 0.1 rad.
    T_rot = T_ref @ se3.exp(np.array([0, 0, 0, 0, 0, 0.1]))
    np.testing.assert_allclose(ape(T_ref, T_rot, "rotation_angle_rad").error, 0.1, atol=1e-12)
    deg = ape(T_ref, T_rot, "rotation_angle_deg").error
    np.testing.assert_allclose(deg, np.rad2deg(0.1), atol=1e-10)


@pytest.mark.parametrize("mode", ["se3", "sim3", "origin"])
def test_alignment_recovers_a_rigid_or_similar_motion(rng, mode):
    T_ref = random_walk(rng)
    G = se3.exp(np.array([3.0, -2.0, 1.0, 0.1, -0.2, 0.7]))
    scale = 1.0 if mode != "sim3" else 0.37
    T_est = se3.inverse(G) @ T_ref
    T_est[:, :3, 3] *= scale
    T_al, S, s = align_trajectory(T_ref, T_est, mode)
    np.testing.assert_allclose(T_al, T_ref, atol=1e-9)
    assert s == pytest.approx(1.0 / scale, abs=1e-12)  # the scale that undoes the shrink
    assert ape(T_ref, T_est, "full_transformation", mode).stats.max < 1e-8
    assert S.shape == (4, 4)


def test_alignment_refuses_a_straight_line():
    T = np.repeat(np.eye(4)[None], 10, axis=0)
    T[:, 0, 3] = np.arange(10.0)
    with pytest.raises(InputError, match="collinear"):
        align_trajectory(T, T, "se3")


def test_rpe_constant_drift(rng):
    T_ref = random_walk(rng, 100)
    # The estimate overshoots every step by 1 cm along x of the body.
    rel = se3.relative(T_ref[:-1], T_ref[1:])
    bias = se3.exp(np.array([0.01, 0, 0, 0, 0, 0]))
    T_est = [T_ref[0]]
    for R in rel:
        T_est.append(T_est[-1] @ R @ bias)
    r = rpe(T_ref, np.stack(T_est), delta=1)
    np.testing.assert_allclose(r.error, 0.01, atol=1e-12)
    assert len(r.error) == 99
    np.testing.assert_array_equal(r.index_pairs[:3], [[0, 1], [1, 2], [2, 3]])


def test_rpe_pairs_frames_and_metres():
    T = np.repeat(np.eye(4)[None], 11, axis=0)
    T[:, 0, 3] = np.arange(11.0) * 0.5  # 0.5 m apart
    np.testing.assert_array_equal(rpe_pairs(T, 5), [[0, 5], [5, 10]])
    assert len(rpe_pairs(T, 5, all_pairs=True)) == 6
    np.testing.assert_array_equal(rpe_pairs(T, 2.0, "m"), [[0, 4], [4, 8]])
    np.testing.assert_array_equal(rpe_pairs(T, 2.0, "m", all_pairs=True)[:2], [[0, 4], [1, 5]])
    with pytest.raises(InputError):
        rpe_pairs(T, 1.5)
    with pytest.raises(InputError):
        rpe_pairs(T, 100, "m")
    with pytest.raises(InputError):
        rpe_pairs(T, 1, "seconds")


def test_association_by_time():
    ref = np.arange(0, 1_000_000_000, 10_000_000)  # 100 Hz
    est = np.array([5_000_000, 21_000_000, 500_000_000, 2_000_000_000])
    i_ref, i_est = associate_by_time(ref, est, max_diff_s=0.004)
    np.testing.assert_array_equal(i_est, [1, 2])
    np.testing.assert_array_equal(i_ref, [2, 50])
    with pytest.raises(InputError, match="no timestamps match"):
        associate_by_time(ref, est + 10**12)


def test_bad_inputs():
    T = np.repeat(np.eye(4)[None], 5, axis=0)
    with pytest.raises(InputError):
        ape(T, T[:4])
    with pytest.raises(InputError):
        ape(T, T, relation="nonsense")
    with pytest.raises(InputError):
        ape(T, T, alignment="affine")
    bad = T.copy()
    bad[2, :3, :3] *= 1.1
    with pytest.raises(InputError, match="rigid"):
        ape(T, bad)
