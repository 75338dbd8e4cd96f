"""Several routes per site (list, show, delete) and exports to MCAP and GeoJSON."""

from __future__ import annotations

import json

import numpy as np
import pytest
from graph_data import circle_path, ground_cloud, line_path

from virtr.core.errors import InputError
from virtr.core.geo import enu_to_geodetic
from virtr.graph import (
    GraphStore,
    build_teach_map,
    delete_route,
    export_geojson,
    export_mcap,
    list_routes,
    route_graph_path,
    route_info,
)
from virtr.io.rosbag import pointcloud2_to_arrays, read_bag_topics

ORIGIN = (43.6605, -79.3957, 112.0)


@pytest.fixture
def site(tmp_path):
    s = tmp_path / "site"
    cloud = ground_cloud()
    build_teach_map(line_path(15.0), cloud, route_graph_path(s, "straight"), cloud_sha256="a" * 64)
    build_teach_map(
        circle_path(8.0, step_rad=0.01),
        cloud,
        route_graph_path(s, "loop"),
        cloud_sha256="a" * 64,
        site="twin",
    )
    (s / "routes" / "empty").mkdir()  # a route folder without a map yet
    return s


def test_list_show_delete(site):
    assert list_routes(site) == ["empty", "loop", "straight"]
    info = route_info(site, "straight")
    assert info["has_map"] and info["vertices"] == 51 and info["submaps"] == 11
    assert info["length_m"] == pytest.approx(15.0) and info["cloud_sha256"] == "a" * 64
    assert info["params"]["crop_radius_m"] == 30.0 and info["created"].endswith("Z")
    assert info["points_per_submap"]["min"] > 0 and info["repeat_runs"] == []
    assert route_info(site, "loop")["length_m"] == pytest.approx(2 * np.pi * 8.0, rel=1e-3)
    assert route_info(site, "empty") == {
        "name": "empty",
        "path": str(site / "routes" / "empty"),
        "has_map": False,
    }
    with pytest.raises(InputError, match=r"routes: \['empty', 'loop', 'straight'\]"):
        route_info(site, "nope")
    with pytest.raises(InputError, match="invalid route name"):
        route_info(site, "../etc")
    delete_route(site, "straight")
    assert list_routes(site) == ["empty", "loop"]
    with pytest.raises(InputError, match="no route 'straight'"):
        delete_route(site, "straight")
    assert list_routes(site.parent / "nosite") == []


def test_export_mcap(site, tmp_path):
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    db = route_graph_path(site, "loop")
    out = tmp_path / "loop_bag"
    counts = export_mcap(db, out, geo_origin=ORIGIN)
    with GraphStore.open(db) as g:
        n_v, n_s = len(g.vertices()), len(g.submap_vertex_ids())
        sm = g.submap(int(g.submap_vertex_ids()[2]))
    assert list(out.glob("*.mcap"))
    topics = read_bag_topics(out)
    assert topics["/teach_map/submaps"] == ("sensor_msgs/msg/PointCloud2", n_s)
    assert topics["/teach_map/cloud"] == ("sensor_msgs/msg/PointCloud2", 1)
    assert topics["/teach_map/path"] == ("nav_msgs/msg/Path", 1)
    assert topics["/tf"] == ("tf2_msgs/msg/TFMessage", n_v)
    assert topics["/teach_map/fix"] == ("sensor_msgs/msg/NavSatFix", n_v)
    assert counts["/tf"] == n_v
    with AnyReader([out], default_typestore=get_typestore(Stores.ROS2_HUMBLE)) as r:
        conns = [c for c in r.connections if c.topic in ("/teach_map/submaps", "/teach_map/path")]
        clouds, paths = [], []
        for c, _, raw in r.messages(connections=conns):
            msg = r.deserialize(raw, c.msgtype)
            (clouds if c.topic.endswith("submaps") else paths).append(msg)
    f = pointcloud2_to_arrays(clouds[2])
    assert clouds[2].header.frame_id == "map"
    got = np.column_stack([f["x"], f["y"], f["z"]])
    np.testing.assert_allclose(got, sm.points_map_m(), atol=1e-4)
    assert {"normal_x", "normal_y", "normal_z"} <= set(f)
    assert len(paths[0].poses) == n_v and paths[0].header.frame_id == "map"


def test_export_geojson(site, tmp_path):
    db = route_graph_path(site, "loop")
    out = export_geojson(db, tmp_path / "loop.geojson", ORIGIN)
    doc = json.loads(out.read_text())
    assert doc["type"] == "FeatureCollection" and "crs" not in doc
    line = doc["features"][0]
    assert line["geometry"]["type"] == "LineString"
    coords = np.array(line["geometry"]["coordinates"])
    with GraphStore.open(db) as g:
        _, _, T = g.vertex_poses()
    llh = enu_to_geodetic(T[:, :3, 3], *ORIGIN)
    np.testing.assert_allclose(coords[:, 0], llh[:, 1], atol=1e-7)  # lon first (RFC 7946)
    np.testing.assert_allclose(coords[:, 1], llh[:, 0], atol=1e-7)
    np.testing.assert_allclose(coords[:, 2], llh[:, 2], atol=1e-3)
    assert abs(coords[:, 1] - ORIGIN[0]).max() < 1e-3  # within ~100 m of the origin
    assert line["properties"]["site"] == "twin" and line["properties"]["num_vertices"] == len(T)
    with pytest.raises(InputError, match="geo_origin"):
        export_geojson(db, tmp_path / "x.geojson", (95.0, 0.0, 0.0))
