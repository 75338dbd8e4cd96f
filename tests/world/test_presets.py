"""Presets: route lengths and clearance, determinism, labels, heightfield vs mesh, errors."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from scipy.spatial import cKDTree

from virtr.core.errors import ConfigError
from virtr.core.labels import SemanticLabel as L
from virtr.core.path import arc_length, closest_points, cumulative_arc_length, resample
from virtr.world import WorldConfig, build_heightfield, build_scene, build_world

ROUTE_M = {"parking": 350.0, "dome": 290.0, "campus": 460.0, "grassy": 250.0}
HALF_WIDTH_M = 0.69  # Warthog 1.38 m wide
MIN_CENTRE_DIST_M = 1.45  # route keeps ~1.5 m from every obstacle (except the dome's tight point)


@pytest.mark.parametrize("preset", sorted(ROUTE_M))
def test_route_length_within_10_percent(preset):
    s = build_scene(preset, seed=0)
    L_m = arc_length(s.route_xy_m)
    assert abs(L_m - ROUTE_M[preset]) <= 0.10 * ROUTE_M[preset]
    assert np.allclose(s.route_xy_m[0], s.route_xy_m[-1], atol=1e-9)  # closed loop
    assert np.max(np.linalg.norm(np.diff(s.route_xy_m, axis=0), axis=1)) <= 0.2501


def _obstacle_distance(preset: str):
    scene = build_scene(preset, seed=0)
    # cell centres inside an obstacle overstate the clearance by up to one cell: use 0.1 m
    # cells where the dome's 0.18 m tight passage must measure below 0.30 m
    res = 0.1 if "tight_point" in scene.notes else 0.2
    hf = build_heightfield(scene, WorldConfig(heightfield_resolution_m=res))
    obst = (hf.surface_z_m - hf.ground_z_m) > 0.05
    r, c = np.nonzero(obst)
    centres = hf.origin_xy_m + np.column_stack([c, r]) * hf.resolution_m
    route = resample(scene.route_xy_m, 0.05)
    d = cKDTree(centres).query(route)[0]
    return scene, hf, route, d


@pytest.mark.parametrize("preset", sorted(ROUTE_M))
def test_route_clear_of_obstacles_and_curbs(preset):
    scene, hf, route, d = _obstacle_distance(preset)
    assert np.all(hf.contains(route))
    s = cumulative_arc_length(route)
    away = np.ones(len(route), dtype=bool)
    tight = scene.notes.get("tight_point")
    if tight:
        away = np.abs(s - tight["arc_length_m"]) > 2.5
        near = ~away
        clearance = d[near].min() - HALF_WIDTH_M
        assert 0.0 < clearance < 0.30
        assert tight["clearance_m"] < 0.30
    assert d[away].min() > MIN_CENTRE_DIST_M
    # drivable: no curb step under the route centre line
    g = hf.sample(route, "ground")
    assert np.max(np.abs(np.diff(g))) < 0.03


def test_dome_has_slalom_and_tight_turns():
    scene = build_scene("dome", 0)
    from virtr.core.path import curvature_per_m

    k = curvature_per_m(resample(scene.route_xy_m, 0.5))
    assert k.max() > 1 / 3.5  # turns of ~3 m radius or tighter
    assert scene.notes["slalom_gates"] >= 3
    gates = np.array([o.center_xy_m for o in scene.objects_of("pole")])
    lat = closest_points(scene.route_xy_m, gates)
    # the route weaves: the gates lie on alternating sides of it, ~2 m away
    assert np.all(np.diff(np.sign(lat.lateral_m)) != 0)
    assert np.allclose(lat.distance_m, 2.0, atol=0.1)


def test_determinism_same_seed_same_world_other_seed_differs(coarse):
    a = build_world("parking", 3, coarse)
    b = build_world("parking", 3, coarse)
    c = build_world("parking", 4, coarse)
    assert np.array_equal(a.mesh.vertices_m, b.mesh.vertices_m)
    assert np.array_equal(a.mesh.triangles, b.mesh.triangles)
    assert np.array_equal(a.mesh.vertex_colors, b.mesh.vertex_colors)
    assert np.array_equal(a.mesh.triangle_labels, b.mesh.triangle_labels)
    assert np.array_equal(a.heightfield.surface_z_m, b.heightfield.surface_z_m)
    assert a.metadata == b.metadata
    assert a.mesh.vertices_m.shape != c.mesh.vertices_m.shape or not np.array_equal(
        a.mesh.vertex_colors, c.mesh.vertex_colors
    )


def test_labels_present(coarse_worlds):
    want = {
        "parking": {L.GROUND, L.ROAD, L.BUILDING, L.CAR, L.VEGETATION, L.POLE, L.MARKING, L.CURB},
        "dome": {L.GROUND, L.BUILDING, L.VEGETATION, L.FENCE, L.POLE, L.SNOW},
        "campus": {L.GROUND, L.ROAD, L.BUILDING, L.CAR, L.VEGETATION, L.POLE, L.MARKING, L.CURB},
        "grassy": {L.GROUND, L.VEGETATION},
    }
    for name, w in coarse_worlds.items():
        assert want[name] <= set(np.unique(w.mesh.triangle_labels).tolist()), name
        assert w.mesh.vertex_colors.dtype == np.uint8
        md = w.metadata
        assert md["route_length_m"] == pytest.approx(arc_length(w.default_route_xy_m))
        assert sum(md["object_counts"].values()) == len(md["scene"]["objects"])


def test_world_geometry_basics(coarse_worlds):
    for w in coarse_worlds.values():
        e = w.extent_xy_m
        he = w.heightfield.extent_xy_m
        assert np.all(he[:2] <= e[:2] - 9.75) and np.all(he[2:] >= e[2:] + 9.75)
        assert 35 < w.geo_origin.lat_deg < 50 and -90 < w.geo_origin.lon_deg < -70
        assert w.default_route_xy_m.shape[1] == 2
        assert np.all(w.heightfield.surface_z_m >= w.heightfield.ground_z_m)


def test_default_resolution_triangle_budget():
    w = build_world("parking", 0)
    assert 5e5 <= w.mesh.num_triangles <= 2e6
    assert w.heightfield.resolution_m == pytest.approx(0.2)


def test_heightfield_matches_mesh_ground():
    import open3d as o3d

    w = build_world("dome", 1, WorldConfig(facade_cell_m=2.0, dome_cell_m=2.0))
    m = w.mesh
    ground = np.isin(m.triangle_labels, [L.GROUND, L.ROAD, L.SNOW, L.CURB])
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(m.vertices_m.astype(np.float32), m.triangles[ground].astype(np.uint32))
    rng = np.random.default_rng(0)
    e = w.extent_xy_m
    xy = rng.uniform(e[:2], e[2:], (2000, 2))
    hf = w.heightfield
    free = (hf.sample(xy, "surface") - hf.sample(xy, "ground")) < 1e-6
    xy = xy[free]
    rays = np.column_stack([xy, np.full(len(xy), 100.0), np.zeros((len(xy), 2)), -np.ones(len(xy))])
    t = scene.cast_rays(o3d.core.Tensor(rays.astype(np.float32)))["t_hit"].numpy()
    z_mesh = 100.0 - t
    err = np.abs(z_mesh - hf.sample(xy, "ground"))
    assert np.all(np.isfinite(t))
    assert np.percentile(err, 95) < 0.02
    assert np.median(err) < 0.005


def test_grassy_is_feature_poor(coarse_worlds):
    def frac_structure_near_route(w, radius=30.0):
        m = w.mesh
        c = m.vertices_m[m.triangles].mean(axis=1)
        d = cKDTree(resample(w.default_route_xy_m, 1.0)).query(c[:, :2])[0]
        near = d < radius
        flat = np.isin(m.triangle_labels, [L.GROUND, L.ROAD, L.SNOW, L.MARKING])
        return float(np.mean(~flat[near]))

    assert frac_structure_near_route(coarse_worlds["grassy"]) < 1e-3
    assert frac_structure_near_route(coarse_worlds["parking"]) > 0.05
    assert coarse_worlds["grassy"].metadata["object_counts"]["tree"] <= 6


def test_unknown_preset_names_valid_ones():
    with pytest.raises(ConfigError, match="parking"):
        build_world("moonbase")


def test_invalid_extent_and_config():
    s = build_scene("grassy")
    with pytest.raises(ConfigError, match="extent"):
        dataclasses.replace(s, extent_xy_m=(0.0, 0.0, 0.0, 0.0))
    with pytest.raises(ConfigError, match="extent"):
        dataclasses.replace(s, extent_xy_m=(10.0, 0.0, -10.0, 5.0))
    with pytest.raises(ConfigError):
        WorldConfig(ground_spacing_m=0.0)
    with pytest.raises(ConfigError):
        WorldConfig(margin_m=float("nan"))
