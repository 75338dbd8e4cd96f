"""Markers, repeat-day changes, save / load, preview."""

from __future__ import annotations

import json

import numpy as np
import pytest
from PIL import Image

from virtr.core.errors import DataError
from virtr.core.labels import SemanticLabel as L
from virtr.core.path import closest_points
from virtr.world import (
    RepeatDayConfig,
    apply_repeat_day,
    load_world,
    place_markers,
    render_preview,
    save_world,
)  # fmt: skip
from virtr.world.builder import scene_of
from virtr.world.terrain import distance_to_polyline


@pytest.mark.parametrize(("preset", "offset"), [("grassy", 1.0), ("dome", -0.8)])
def test_markers_at_requested_offset(coarse_worlds, preset, offset):
    w = coarse_worlds[preset]
    m = place_markers(w, lateral_offset_m=offset, spacing_m=7.5, size_m=0.3, color="orange")
    assert len(m.markers) == int(np.ceil((m.metadata["route_length_m"] - 3.75) / 7.5))
    pos = np.array([mk.position_m for mk in m.markers])
    cp = closest_points(w.default_route_xy_m, pos[:, :2])
    assert np.allclose(cp.lateral_m, offset, atol=0.01)
    s = np.array([mk.route_arc_length_m for mk in m.markers])
    assert np.allclose(np.diff(s), 7.5, atol=1e-9)
    # geometry in the mesh: two MARKING triangles per mark, 1 cm above the ground
    n_new = int(
        np.sum(m.mesh.triangle_labels == L.MARKING) - np.sum(w.mesh.triangle_labels == L.MARKING)
    )
    assert n_new == 2 * len(m.markers)
    ground = m.heightfield.sample(pos[:, :2], "ground")
    assert np.allclose(pos[:, 2] - ground, 0.01, atol=0.01)
    assert w.markers == ()  # input unchanged


def test_repeat_day_changes_do_what_they_say(coarse_worlds):
    w = coarse_worlds["parking"]
    n_cars = w.metadata["object_counts"]["car"]
    cfg = RepeatDayConfig(
        cars_moved_fraction=0.25, car_max_displacement_m=0.8, cars_added=4, cars_removed=3,
        pedestrians=3, snow_fraction=0.3, snow_depth_m=0.05, vegetation_scale=1.5,
    )  # fmt: skip
    r = apply_repeat_day(w, cfg, seed=7)
    ch = r.changes
    assert len(ch["cars_removed"]) == 3
    assert ch["cars_moved_requested"] == round(0.25 * (n_cars - 3))
    assert len(ch["cars_moved"]) == ch["cars_moved_requested"]
    assert len(ch["cars_added"]) == 4
    assert r.metadata["object_counts"]["car"] == n_cars - 3 + 4
    before = {o.uid: o for o in scene_of(w).objects_of("car")}
    after = {o.uid: o for o in scene_of(r).objects_of("car")}
    assert not set(ch["cars_removed"]) & set(after)
    route = w.default_route_xy_m
    for mv in ch["cars_moved"]:
        d = np.linalg.norm(np.subtract(after[mv["uid"]].center_xy_m, before[mv["uid"]].center_xy_m))
        assert 0.0 < d <= 0.8 + 1e-9
        assert d == pytest.approx(mv["displacement_m"])
    for o in after.values():
        corners = np.asarray(o.center_xy_m)[None] + np.array(
            [[2.25, 0.9], [-2.25, -0.9]]
        ) @ np.array(
            [[np.cos(o.yaw_rad), np.sin(o.yaw_rad)], [-np.sin(o.yaw_rad), np.cos(o.yaw_rad)]]
        )
        assert distance_to_polyline(route, corners).min() >= 1.5
    # snow: label present, ground raised by at most the depth, about the requested share
    assert np.any(r.mesh.triangle_labels == L.SNOW)
    dz = r.heightfield.ground_z_m - w.heightfield.ground_z_m
    assert dz.min() >= -1e-9 and dz.max() == pytest.approx(0.05, abs=1e-6)
    assert 0.2 < np.mean(dz > 0.005) < 0.4
    # vegetation grew
    t0 = {o.uid: o for o in scene_of(w).objects_of("tree")}
    for o in scene_of(r).objects_of("tree"):
        assert o.crown_radius_m == pytest.approx(1.5 * t0[o.uid].crown_radius_m)
    # pedestrians walk near the route, and move
    assert len(r.pedestrians) == 3 and ch["pedestrians"] == 3
    for p in r.pedestrians:
        a, b = p.position_at(0.0), p.position_at(3.0)
        assert 0.5 < np.linalg.norm(b - a) <= 3.0 * p.speed_mps + 1e-9
        assert distance_to_polyline(route, np.asarray(p.path_xy_m)).max() < 5.0
    # the teach-day world is unchanged and a no-op change rebuilds it exactly
    same = apply_repeat_day(w, RepeatDayConfig(), seed=0)
    assert np.array_equal(same.mesh.vertices_m, w.mesh.vertices_m)
    assert np.array_equal(same.mesh.vertex_colors, w.mesh.vertex_colors)


def test_save_load_round_trip(tmp_path, coarse_worlds):
    w = place_markers(coarse_worlds["dome"], 1.0, 20.0)
    w = apply_repeat_day(w, RepeatDayConfig(pedestrians=2), seed=1)
    truth = save_world(w, tmp_path / "site")
    assert {p.name for p in truth.iterdir()} == {"world.ply", "heightfield.npz", "world.json"}
    site = json.loads((tmp_path / "site" / "site.json").read_text())
    assert site["geo_origin"]["lat_deg"] == w.geo_origin.lat_deg
    assert site["provenance"]["preset"] == "dome" and "ENU" in site["map_frame"]
    meta = json.loads((truth / "world.json").read_text())
    assert meta["label_names"]["10"] == "snow"
    g = load_world(tmp_path / "site")
    assert np.allclose(g.mesh.vertices_m, w.mesh.vertices_m, atol=1e-4)  # float32 on disk
    assert np.array_equal(g.mesh.triangles, w.mesh.triangles)
    assert np.array_equal(g.mesh.vertex_colors, w.mesh.vertex_colors)
    assert np.array_equal(g.mesh.triangle_labels, w.mesh.triangle_labels)
    assert np.array_equal(g.heightfield.ground_z_m, w.heightfield.ground_z_m)
    assert np.array_equal(g.heightfield.surface_z_m, w.heightfield.surface_z_m)
    assert np.array_equal(g.default_route_xy_m, w.default_route_xy_m)
    assert len(g.markers) == len(w.markers) and len(g.pedestrians) == 2
    assert np.allclose(g.pedestrians[0].position_at(4.0), w.pedestrians[0].position_at(4.0))
    assert g.changes == json.loads(json.dumps(w.changes))
    assert g.name == "dome" and g.seed == 0 and g.geo_origin == w.geo_origin
    # site.json is not overwritten; a loaded world can still be changed
    (tmp_path / "site" / "site.json").write_text('{"keep": true}')
    save_world(g, tmp_path / "site")
    assert json.loads((tmp_path / "site" / "site.json").read_text()) == {"keep": True}
    r = apply_repeat_day(g, RepeatDayConfig(snow_fraction=0.5), seed=2)
    assert r.changes["snow"]["fraction"] == 0.5


def test_missing_and_corrupt_files(tmp_path, coarse_worlds):
    with pytest.raises(DataError, match=r"world\.json.*virtr world --preset"):
        load_world(tmp_path / "nothing")
    site = tmp_path / "s"
    save_world(coarse_worlds["grassy"], site)
    good_ply = (site / "truth" / "world.ply").read_bytes()
    (site / "truth" / "world.ply").write_bytes(good_ply[: len(good_ply) // 3])
    with pytest.raises(DataError, match=r"world\.ply"):
        load_world(site)
    (site / "truth" / "world.ply").write_bytes(good_ply)
    (site / "truth" / "heightfield.npz").write_bytes(b"not a zip")
    with pytest.raises(DataError, match=r"heightfield\.npz"):
        load_world(site)
    (site / "truth" / "heightfield.npz").unlink()
    with pytest.raises(DataError, match=r"missing .*heightfield\.npz"):
        load_world(site)
    (site / "truth" / "world.json").write_text("{ broken")
    with pytest.raises(DataError, match=r"world\.json"):
        load_world(site)


def test_preview_png(tmp_path, coarse_worlds):
    w = place_markers(coarse_worlds["parking"], 1.0, 10.0)
    out = render_preview(w, tmp_path / "p.png", width_px=400)
    im = Image.open(out)
    assert max(im.size) == 400 and out.stat().st_size < 300_000
    lab = render_preview(w, tmp_path / "l.png", color_by="label", width_px=300)
    assert lab.exists()
