"""Submap targets built in idle-time steps: the same target, the same estimates."""

from __future__ import annotations

import numpy as np
import pytest
from synthetic import box_room

from virtr.core import se3
from virtr.core.errors import ConfigError, InputError
from virtr.core.types import Submap
from virtr.localize.chain import ChainConfig, LocalizationChain, TeachVertices
from virtr.localize.voxel_map import TargetBuild, make_target


@pytest.mark.parametrize("given", ["nothing", "normals", "normals+planarity", "planarity"])
def test_a_stepwise_build_equals_make_target(given: str) -> None:
    pts = box_room(seed=1, spacing=0.3)
    whole = make_target(pts)
    normals = whole.normals.copy() if "normals" in given else None
    if normals is not None:
        normals[::50] = 0.0  # missing normals are re-estimated
    planarity = np.full(len(pts), 0.7) if "planarity" in given else None
    ref = make_target(pts, normals, planarity)
    build = TargetBuild(pts, normals, planarity, chunk_points=997)
    with pytest.raises(InputError, match="before the build finished"):
        build.result()
    steps = 1
    while not build.step():
        steps += 1
    expected_steps = 1 if given == "normals+planarity" else 1 + -(-len(pts) // 997)
    assert steps == expected_steps
    got = build.result()
    np.testing.assert_array_equal(got.normals, ref.normals)
    np.testing.assert_array_equal(got.planarity, ref.planarity)
    assert got.num_points == len(pts)


def _route(n: int = 40, spacing_m: float = 0.3, submap_every: int = 5):
    T = np.stack([se3.pose_from_xyz_yaw(k * spacing_m, 0.0, 0.0, 0.0) for k in range(n)])
    V = TeachVertices.straight(T, (np.arange(n) // submap_every) * submap_every)
    room = box_room(seed=2, spacing=0.3)
    calls: list[int] = []

    def submaps(i: int) -> Submap:
        calls.append(i)
        pts = (room - T[i, :3, 3]).astype(np.float32)  # the room seen from vertex i
        return Submap(i, T[i], pts, np.zeros_like(pts), 0.3)

    return T, V, room, submaps, calls


def test_prefetch_prepares_the_next_submaps_and_changes_no_estimate() -> None:
    T, V, room, submaps, calls = _route()
    cfg = ChainConfig(prefetch_ahead=12)
    plain, eager = LocalizationChain(V, submaps, cfg), LocalizationChain(V, submaps, cfg)
    for c in (plain, eager):
        c.initialize(0, np.eye(4))
    assert not LocalizationChain(V, submaps, cfg).prefetch()  # not initialized: nothing to do
    while eager.prefetch():
        pass
    # the trunk's submap and the next ones within 12 vertices: 0, 5, 10 (cache 4 keeps a slot)
    assert calls == [0, 5, 10]
    assert not eager.prefetch()
    rng = np.random.default_rng(0)
    for k in range(12):
        T_odom = se3.pose_from_xyz_yaw(0.25 * k, 0.0, 0.0, 0.0)
        scan_base = room - T_odom[:3, 3] + rng.normal(0.0, 0.01, room.shape)
        a = plain.update(10**8 * k, T_odom, scan_base[::3])
        while eager.prefetch():
            pass
        b = eager.update(10**8 * k, T_odom, scan_base[::3])
        assert a.accepted and b.accepted
        np.testing.assert_array_equal(a.T_map_base, b.T_map_base)
        assert a.trunk_index == b.trunk_index
    assert abs(a.T_map_base[0, 3] - 0.25 * 11) < 0.02


def test_chain_config_checks_the_cache() -> None:
    with pytest.raises(ConfigError, match="target_cache"):
        ChainConfig(target_cache=1)


def test_the_chain_with_curvature_terms_localizes_and_keeps_a_five_strain_state() -> None:
    from virtr.localize.deformation import NUM_STRAIN, DeformationConfig

    T, V, room, submaps, calls = _route()
    cfg = ChainConfig(deformation=DeformationConfig(curvature_sigma_per_m=0.002))
    chain = LocalizationChain(V, submaps, cfg)
    chain.initialize(0, np.eye(4))
    rng = np.random.default_rng(0)
    for k in range(8):
        T_odom = se3.pose_from_xyz_yaw(0.25 * k, 0.0, 0.0, 0.0)
        scan_base = room - T_odom[:3, 3] + rng.normal(0.0, 0.01, room.shape)
        out = chain.update(10**8 * k, T_odom, scan_base[::3])
        assert out.accepted
        assert out.strain_map.shape == (NUM_STRAIN,) and np.abs(out.strain_map).max() < 0.01
    assert abs(out.T_map_base[0, 3] - 0.25 * 7) < 0.02 and abs(out.T_map_base[1, 3]) < 0.02


def test_a_bend_that_trades_with_the_position_is_dropped_for_the_strain_alone() -> None:
    from virtr.localize.deformation import DeformationConfig

    T, V, room, submaps, calls = _route()
    strain_only = ChainConfig(deformation=DeformationConfig())
    always_refit = ChainConfig(
        deformation=DeformationConfig(curvature_sigma_per_m=0.002, curvature_max_inflation=1.0)
    )
    chains = [LocalizationChain(V, submaps, c) for c in (strain_only, always_refit)]
    for c in chains:
        c.initialize(0, np.eye(4))
    rng = np.random.default_rng(0)
    for k in range(5):
        T_odom = se3.pose_from_xyz_yaw(0.25 * k, 0.0, 0.0, 0.0)
        scan_base = (room - T_odom[:3, 3] + rng.normal(0.0, 0.01, room.shape))[::3]
        a, b = (c.update(10**8 * k, T_odom, scan_base) for c in chains)
        np.testing.assert_allclose(a.T_map_base, b.T_map_base, atol=1e-12)
        np.testing.assert_allclose(a.strain_map, b.strain_map, atol=1e-12)
