"""virtr's APE / RPE equal evo's on the real KITTI 00 and TUM fr2_desk trajectories.

evo is the reference: its file_interface reads the files, its sync associates the TUM pair,
its metrics compute the numbers. virtr reads the same files with its own readers and must
agree to 1e-6 on every statistic evo reports (absolute; sse relative to max(1, sse)).
"""

from __future__ import annotations

import copy

import numpy as np
import pytest

from virtr.evaluate.pose_error import ape, rpe
from virtr.evaluate.sync import associate_by_time
from virtr.evaluate.trajectory_io import read_kitti_poses, read_tum_trajectory

evo_metrics = pytest.importorskip("evo.core.metrics")
from evo.core import sync as evo_sync  # noqa: E402
from evo.core.units import Unit  # noqa: E402
from evo.tools import file_interface as evo_fi  # noqa: E402

TOL = 1e-6


def _evo(ref, est, metric, relation, alignment, delta=1, delta_unit="frames", all_pairs=False):
    ref, est = copy.deepcopy(ref), copy.deepcopy(est)
    if alignment in ("se3", "sim3", "scale"):
        est.align(ref, correct_scale=alignment == "sim3", correct_only_scale=alignment == "scale")
    elif alignment == "origin":
        est.align_origin(ref)
    rel = evo_metrics.PoseRelation[relation]
    if metric == "ape":
        m = evo_metrics.APE(rel)
    else:
        unit = Unit.meters if delta_unit == "m" else Unit.frames
        m = evo_metrics.RPE(rel, delta, unit, all_pairs=all_pairs)
    m.process_data((ref, est))
    return m.get_all_statistics(), m.error


def _compare(evo_stats, evo_err, ours):
    assert len(ours.error) == len(evo_err)
    for k, v in ours.stats.evo().items():
        scale = max(1.0, abs(evo_stats[k])) if k == "sse" else 1.0
        assert abs(v - evo_stats[k]) / scale <= TOL, (k, v, evo_stats[k])
    np.testing.assert_allclose(ours.error, evo_err, atol=TOL, rtol=0)
    return max(abs(v - evo_stats[k]) for k, v in ours.stats.evo().items() if k != "sse")


@pytest.fixture(scope="module")
def kitti(evo_data):
    gt, orb = evo_data / "KITTI_00_gt.txt", evo_data / "KITTI_00_ORB.txt"
    return (
        evo_fi.read_kitti_poses_file(gt),
        evo_fi.read_kitti_poses_file(orb),
        read_kitti_poses(gt),
        read_kitti_poses(orb),
    )


@pytest.fixture(scope="module")
def tum(evo_data):
    gt, orb = evo_data / "fr2_desk_groundtruth.txt", evo_data / "fr2_desk_ORB.txt"
    e_ref, e_est = evo_sync.associate_trajectories(
        evo_fi.read_tum_trajectory_file(gt), evo_fi.read_tum_trajectory_file(orb), max_diff=0.01
    )
    s_ref, T_ref = read_tum_trajectory(gt)
    s_est, T_est = read_tum_trajectory(orb)
    i_ref, i_est = associate_by_time(s_ref, s_est, max_diff_s=0.01)
    return e_ref, e_est, T_ref[i_ref], T_est[i_est]


def test_readers_match_evo(kitti, tum):
    e_gt, _, gt, _ = kitti
    np.testing.assert_array_equal(gt, np.stack(e_gt.poses_se3))
    e_ref, e_est, T_ref, T_est = tum
    assert len(T_ref) == e_ref.num_poses == e_est.num_poses == 2174
    np.testing.assert_allclose(T_ref[:, :3, 3], e_ref.positions_xyz, atol=1e-12)
    np.testing.assert_allclose(np.stack(e_est.poses_se3), T_est, atol=1e-12)


APE_CASES = [
    ("translation_part", "none"),
    ("translation_part", "se3"),
    ("translation_part", "sim3"),
    ("translation_part", "scale"),
    ("translation_part", "origin"),
    ("rotation_angle_deg", "se3"),
    ("rotation_angle_rad", "origin"),
    ("rotation_part", "none"),
    ("full_transformation", "sim3"),
]


@pytest.mark.parametrize(("relation", "alignment"), APE_CASES)
@pytest.mark.parametrize("dataset", ["kitti", "tum"])
def test_ape_equals_evo(request, dataset, relation, alignment):
    e_ref, e_est, T_ref, T_est = request.getfixturevalue(dataset)
    stats, err = _evo(e_ref, e_est, "ape", relation, alignment)
    _compare(stats, err, ape(T_ref, T_est, relation, alignment))


RPE_CASES = [
    ("translation_part", "none", {"delta": 1}),
    ("translation_part", "sim3", {"delta": 10, "all_pairs": True}),
    ("rotation_angle_deg", "none", {"delta": 1}),
    ("rotation_angle_rad", "origin", {"delta": 10, "all_pairs": True}),
    ("full_transformation", "se3", {"delta": 5}),
]
RPE_METRES = {"kitti": (100.0, 20.0), "tum": (1.0, 0.25)}


@pytest.mark.parametrize(("relation", "alignment", "kw"), RPE_CASES)
@pytest.mark.parametrize("dataset", ["kitti", "tum"])
def test_rpe_frames_equals_evo(request, dataset, relation, alignment, kw):
    e_ref, e_est, T_ref, T_est = request.getfixturevalue(dataset)
    stats, err = _evo(e_ref, e_est, "rpe", relation, alignment, **kw)
    _compare(stats, err, rpe(T_ref, T_est, relation, alignment=alignment, **kw))


@pytest.mark.parametrize("all_pairs", [False, True])
@pytest.mark.parametrize("dataset", ["kitti", "tum"])
def test_rpe_metres_equals_evo(request, dataset, all_pairs):
    e_ref, e_est, T_ref, T_est = request.getfixturevalue(dataset)
    delta = RPE_METRES[dataset][int(all_pairs)]
    kw = {"delta": delta, "delta_unit": "m", "all_pairs": all_pairs}
    for relation in ("translation_part", "rotation_angle_deg"):
        stats, err = _evo(e_ref, e_est, "rpe", relation, "sim3", **kw)
        _compare(stats, err, rpe(T_ref, T_est, relation, alignment="sim3", **kw))


def test_headline_numbers(kitti, tum):
    """Pinned values (computed by evo 1.38), so a regression shows in metres, not only as a
    mismatch with whatever evo is installed."""
    _, _, gt, orb = kitti
    assert ape(gt, orb, "translation_part", "sim3").stats.rmse == pytest.approx(
        0.937709074, abs=TOL
    )
    assert ape(gt, orb, "translation_part", "se3").stats.rmse == pytest.approx(1.303449715, abs=TOL)
    _, _, T_ref, T_est = tum
    r = ape(T_ref, T_est, "translation_part", "sim3")
    assert r.stats.rmse == pytest.approx(0.006123163, abs=TOL)
    assert rpe(T_ref, T_est).stats.rmse == pytest.approx(0.003490321, abs=TOL)
