"""Path association: vertex and submap spacing, cylinder crop, voxels, normals, transforms."""

from __future__ import annotations

import numpy as np
import pytest
from graph_data import box_cloud, circle_path, ground_cloud, line_path, poses_path

from virtr.core import se3
from virtr.core.config import config_to_dict
from virtr.core.errors import ConfigError, DataError, InputError
from virtr.graph import AssociationConfig, GraphStore, build_teach_map
from virtr.graph.cloud import CylinderCropper, estimate_normals, voxelize
from virtr.graph.select import greedy_keyframes


def _gaps(T: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    d = np.linalg.norm(np.diff(T[:, :3, 3], axis=0), axis=1)
    a = np.linalg.norm(se3.so3_log(se3.relative(T[:-1], T[1:])[:, :3, :3]), axis=1)
    return d, np.degrees(a)


def _build(tmp_path, path, cloud, **cfg):
    db = tmp_path / "route" / "graph.sqlite"
    rep = build_teach_map(path, cloud, db, AssociationConfig(**cfg), cloud_sha256="ab" * 32)
    return db, rep


def test_line_vertex_and_submap_spacing(tmp_path):
    path = line_path(30.0, step_m=0.05)
    db, rep = _build(tmp_path, path, ground_cloud())
    with GraphStore.open(db) as g:
        _, _, T = g.vertex_poses()
        sv = g.submap_vertex_ids()
    d, _ = _gaps(T)
    # every gap is the first sample at >= 0.3 m: [0.3, 0.3 + one 0.05 m step); last may be short
    assert np.all(d[:-1] >= 0.3 - 1e-9) and np.all(d[:-1] < 0.3 + 0.05 - 1e-9)
    np.testing.assert_allclose(d[:-1], 0.3, atol=1e-9)
    assert len(T) == rep.num_vertices == 101  # 0, 0.3, ..., 30.0
    ds, _ = _gaps(T[sv])
    np.testing.assert_allclose(ds, 1.5, atol=1e-9)  # submap vertices land on vertices
    assert rep.num_submaps == len(sv) == 21
    assert rep.route_length_m == pytest.approx(30.0, abs=1e-9)


def test_circle_turn_thresholds(tmp_path):
    # radius 1 m: 10 deg of turn is 0.175 m of arc, so the angle rule makes the vertices
    path = circle_path(1.0, turns=1.0, step_rad=0.002)
    db, _ = _build(tmp_path, path, ground_cloud(spacing_m=1.0))
    with GraphStore.open(db) as g:
        _, _, T = g.vertex_poses()
        sv = g.submap_vertex_ids()
    d, a = _gaps(T)
    step_deg = np.degrees(0.002)
    assert np.all(a[:-1] >= 10.0 - 1e-6) and np.all(a[:-1] < 10.0 + step_deg + 1e-6)
    assert np.all(d < 0.3)
    _, a_sub = _gaps(T[sv])
    # 30 deg measured at vertices 10 deg apart: exactly 3 vertex gaps
    assert np.all(a_sub >= 30.0 - 1e-6) and np.all(a_sub < 30.0 + 3 * step_deg + 1e-6)


def test_pure_rotation_makes_vertices_every_10_deg():
    yaw = np.radians(np.arange(0.0, 90.01, 0.5))
    T = np.array([se3.pose_from_xyz_yaw(0, 0, 0, y) for y in yaw])
    keep = greedy_keyframes(T, 0.3, np.radians(10.0))
    np.testing.assert_allclose(np.degrees(yaw[keep]), np.arange(0.0, 90.01, 10.0), atol=1e-9)


@pytest.mark.parametrize("frame", ["vertex", "map"])
def test_cylinder_crop_is_exact(frame):
    cloud = box_cloud(seed=1, n=200_000)
    normals = np.tile([0.0, 0.0, 1.0], (len(cloud), 1))
    T = se3.exp(np.array([3.0, -2.0, 1.0, 0.15, -0.1, 0.7]))  # tilted vertex
    cfg = AssociationConfig(
        crop_radius_m=20.0, crop_z_min_m=-4.0, crop_z_max_m=9.0, crop_frame=frame
    )
    c = CylinderCropper(cloud, normals, 20.0, -4.0, 9.0, frame, cfg.crop_query_radius_m)
    p_v, n_v = c.crop(T)
    # brute force over all points
    q_v = (se3.inverse(T) @ np.column_stack([cloud, np.ones(len(cloud))]).T).T[:, :3]
    if frame == "vertex":
        r2, z = q_v[:, 0] ** 2 + q_v[:, 1] ** 2, q_v[:, 2]
    else:
        r2 = (cloud[:, 0] - T[0, 3]) ** 2 + (cloud[:, 1] - T[1, 3]) ** 2
        z = cloud[:, 2] - T[2, 3]
    inside = (r2 <= 400.0) & (z >= -4.0) & (z <= 9.0)
    assert len(p_v) == int(inside.sum()) > 10_000
    np.testing.assert_allclose(p_v, q_v[inside], atol=1e-5)  # float32 storage
    np.testing.assert_allclose(n_v, np.tile(T[2, :3], (len(n_v), 1)), atol=1e-6)


def test_crop_through_the_store(tmp_path):
    cloud = box_cloud(seed=2, n=100_000, half_m=40.0)
    path = line_path(3.0)
    db, rep = _build(
        tmp_path,
        path,
        cloud,
        voxel_size_m=0.0,
        crop_radius_m=12.0,
        crop_z_min_m=-2.0,
        crop_z_max_m=5.0,
    )
    with GraphStore.open(db) as g:
        for vid in g.submap_vertex_ids():
            sm = g.submap(int(vid))
            v = sm.points_vertex_m.astype(np.float64)
            assert np.all(np.hypot(v[:, 0], v[:, 1]) <= 12.0 + 1e-4)
            assert v[:, 2].min() >= -2.0 - 1e-4 and v[:, 2].max() <= 5.0 + 1e-4
            rel = cloud - sm.T_map_vertex[:3, 3]
            want = (np.hypot(rel[:, 0], rel[:, 1]) <= 12.0) & (rel[:, 2] >= -2) & (rel[:, 2] <= 5)
            assert sm.num_points == int(want.sum())
    assert rep.points_per_submap[0] > 1000


def test_voxel_size_is_respected():
    rng = np.random.default_rng(3)
    p = rng.uniform(-5, 5, (50_000, 3))
    for vs in (0.9, 0.37):
        v = voxelize(p, vs)
        keys = np.floor(v / vs).astype(np.int64)
        assert len(np.unique(keys, axis=0)) == len(v)  # one point per voxel
        assert len(v) == len(np.unique(np.floor(p / vs).astype(np.int64), axis=0))
        k0 = keys[0]
        members = np.all(np.floor(p / vs).astype(np.int64) == k0, axis=1)
        np.testing.assert_allclose(v[0], p[members].mean(axis=0), atol=1e-12)


def test_build_uses_the_voxel_size(tmp_path):
    db, _ = _build(tmp_path, line_path(4.0), ground_cloud(spacing_m=0.2), voxel_size_m=1.2)
    with GraphStore.open(db) as g:
        sm = g.submap(0)
        pm = sm.points_map_m()
        keys = np.floor(pm / 1.2 + 1e-9).astype(np.int64)
        assert len(np.unique(keys, axis=0)) == sm.num_points
        assert sm.voxel_size_m == 1.2
        assert g.metadata["params"]["voxel_size_m"] == 1.2


def test_normals_of_a_plane(tmp_path):
    g = ground_cloud(spacing_m=0.3, jitter_m=0.1)
    g[:, 2] = 0.2 * g[:, 0] - 0.1 * g[:, 1]
    n_true = np.array([-0.2, 0.1, 1.0]) / np.linalg.norm([-0.2, 0.1, 1.0])
    n = estimate_normals(voxelize(g, 0.9), 16)
    assert np.abs(n @ n_true).min() > 1 - 1e-9
    db, _ = _build(tmp_path, line_path(3.0), g)
    with GraphStore.open(db) as st:
        sm = st.submap(0)
        n_map = sm.normals_vertex.astype(np.float64) @ sm.T_map_vertex[:3, :3].T
        assert np.abs(n_map @ n_true).min() > 1 - 1e-6  # float32 storage
        np.testing.assert_allclose(np.linalg.norm(sm.normals_vertex, axis=1), 1.0, atol=1e-6)


def test_relative_transforms_are_consistent(tmp_path):
    rng = np.random.default_rng(4)
    xi = np.zeros((400, 6))
    xi[:, 0] = 0.05
    xi[:, 3:5] = rng.normal(0, 0.01, (400, 2))  # small roll/pitch wobble
    xi[:, 5] = 0.02 * np.sin(np.arange(400) / 30)
    T = [se3.pose_from_xyz_yaw(0, 0, 0, 0.3)]
    for x in xi:
        T.append(T[-1] @ se3.exp(x))
    db, _ = _build(tmp_path, poses_path(np.array(T)), ground_cloud())
    with GraphStore.open(db) as g:
        vs = {v.id: v for v in g.vertices()}
        for v in vs.values():
            sv = vs[v.submap_vertex_id]
            np.testing.assert_allclose(
                sv.T_map_vertex @ v.T_submapvertex_vertex, v.T_map_vertex, atol=1e-9
            )
            assert sv.submap_vertex_id == sv.id
        for e in g.edges():
            assert (e.to_id, e.run_kind, e.edge_type) == (e.from_id + 1, "teach", "temporal")
            np.testing.assert_allclose(
                vs[e.from_id].T_map_vertex @ e.T_from_to, vs[e.to_id].T_map_vertex, atol=1e-9
            )


def test_links_nearest_and_previous(tmp_path):
    for mode in ("nearest", "previous"):
        db, _ = _build(tmp_path / mode, line_path(10.0), ground_cloud(), submap_link=mode)
        with GraphStore.open(db) as g:
            last_sv_x = g.vertex(int(g.submap_vertex_ids()[-1])).T_map_vertex[0, 3]
            for v in g.vertices():
                gap = v.T_submapvertex_vertex[0, 3]  # along +x
                if v.T_map_vertex[0, 3] > last_sv_x:  # past the last submap: only previous
                    assert 0.0 < gap < 1.5
                elif mode == "previous":
                    assert 0.0 <= gap < 1.5 - 1e-9
                else:
                    assert abs(gap) <= 0.75 + 1e-9


def test_path_outside_the_cloud(tmp_path):
    cloud = ground_cloud(x_range=(-40.0, 40.0))
    path = line_path(150.0)  # leaves the cloud's 30 m crop reach after x = 70 m
    with pytest.raises(InputError, match="no map") as ei:
        _build(tmp_path, path, cloud)
    assert "allow_empty_submaps" in str(ei.value)
    db, rep = _build(tmp_path, path, cloud, allow_empty_submaps=True)
    assert len(rep.unsupported_vertex_ranges) == 1
    a, b = rep.unsupported_vertex_ranges[0]
    with GraphStore.open(db) as g:
        x = [g.vertex(i).T_map_vertex[0, 3] for i in (a - 1, a, b)]
    # the cloud ends at x = 40 m: the submap at 70.5 m is the first beyond 30 m of it, and
    # vertices from 69.75 m on link to it (nearest)
    assert x[0] < 69.75 < x[1] < 70.5 and x[2] == pytest.approx(150.0)
    assert rep.thin_ranges_m and rep.thin_ranges_m[-1][1] == pytest.approx(150.0)
    assert rep.points_per_submap[0] == 0
    far = line_path(10.0, y_m=500.0)
    with pytest.raises(DataError, match="does not meet the cloud"):
        _build(tmp_path, far, cloud, allow_empty_submaps=True)


def test_bad_cloud_and_config(tmp_path):
    cloud = ground_cloud()
    cloud[7, 1] = np.nan
    with pytest.raises(InputError, match="NaN"):
        _build(tmp_path, line_path(3.0), cloud)
    with pytest.raises(InputError, match=r"\(M, 3\)"):
        _build(tmp_path, line_path(3.0), np.zeros((5, 2)))
    with pytest.raises(ConfigError, match="crop_frame"):
        AssociationConfig(crop_frame="lidar")
    with pytest.raises(ConfigError, match="voxel_size_m"):
        AssociationConfig(voxel_size_m=-1.0)
    assert not (tmp_path / "route" / "graph.sqlite").exists()


def test_report_and_saved_params(tmp_path):
    cfg = {"vertex_spacing_m": 0.5, "thin_submap_points": 10**6}
    db, rep = _build(tmp_path, line_path(12.0), ground_cloud(), **cfg)
    assert rep.thin_ranges_m == [(0.0, pytest.approx(12.0))]  # every submap is "thin"
    lo, med, hi = rep.points_per_submap
    assert 0 < lo <= med <= hi
    with GraphStore.open(db) as g:
        assert g.metadata["params"] == config_to_dict(AssociationConfig(**cfg))
        assert g.metadata["cloud_sha256"] == "ab" * 32
        assert g.metadata["route"] == "route"
    assert "submaps" in rep.summary() and rep.to_dict()["num_vertices"] == rep.num_vertices
