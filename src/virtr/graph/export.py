"""Export a route's teach map for viewers: MCAP (Foxglove, RViz) and GeoJSON (WGS84).

MCAP topics (ROS 2 Humble message types, all in the ``map`` frame):

- ``/teach_map/submaps`` sensor_msgs/PointCloud2, one per submap, stamped at its vertex's
  time, fields x y z normal_x normal_y normal_z (float32);
- ``/teach_map/cloud`` one PointCloud2 with the union of all submaps (duplicates dropped);
- ``/teach_map/path`` one nav_msgs/Path of the teach vertices;
- ``/tf`` map -> base_link at every teach vertex's time;
- ``/teach_map/fix`` sensor_msgs/NavSatFix per vertex, when a geo origin is given.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np

from virtr.core.errors import InputError
from virtr.graph.store import GraphStore

GeoOrigin = tuple[float, float, float]
"""(lat_deg, lon_deg, alt_m) WGS84 origin of the site's ENU map frame (site.json)."""


def _check_origin(geo_origin: Any) -> GeoOrigin:
    try:
        lat, lon, alt = (float(x) for x in geo_origin)
    except (TypeError, ValueError):
        raise InputError(
            f"geo_origin must be (lat_deg, lon_deg, alt_m), got {geo_origin!r}; read it from "
            "the site's site.json"
        ) from None
    if not (abs(lat) <= 90 and abs(lon) <= 180 and np.isfinite(alt)):
        raise InputError(f"geo_origin {geo_origin!r} is out of range (lat, lon in degrees)")
    return lat, lon, alt


def export_mcap(
    db: str | os.PathLike[str],
    out_path: str | os.PathLike[str],
    geo_origin: GeoOrigin | None = None,
    map_frame: str = "map",
    base_frame: str = "base_link",
) -> dict[str, int]:
    """Write the route's teach map as a ROS 2 bag with MCAP storage (a folder).

    Args:
        db: the route's graph.sqlite.
        out_path: the bag folder to create (must not exist).
        geo_origin: (lat_deg, lon_deg, alt_m) of the map frame, to add NavSatFix messages.
        map_frame, base_frame: TF frame names.

    Returns:
        Messages written per topic.
    """
    from virtr.core.geo import enu_to_geodetic
    from virtr.io.rosbag import BagWriter

    origin = None if geo_origin is None else _check_origin(geo_origin)
    with GraphStore.open(db) as g:
        ids, stamps, T = g.vertex_poses("teach")
        sv_ids = g.submap_vertex_ids()
        index = {int(v): k for k, v in enumerate(ids)}
        with BagWriter(out_path, storage="mcap") as bag:
            t0 = int(stamps[0])
            bag.write_path("/teach_map/path", t0, map_frame, stamps, T)
            union = []
            for vid in sv_ids:
                sm = g.submap(int(vid))
                p_map = sm.points_map_m()
                n_map = sm.normals_vertex.astype(np.float64) @ sm.T_map_vertex[:3, :3].T
                bag.write_pointcloud(
                    "/teach_map/submaps", int(stamps[index[int(vid)]]), map_frame, p_map, n_map
                )
                union.append(np.concatenate([p_map, n_map], axis=1).astype(np.float32))
            allp = np.concatenate(union) if union else np.zeros((0, 6), np.float32)
            _, first = np.unique(np.round(allp[:, :3], 3), axis=0, return_index=True)
            allp = allp[np.sort(first)]
            bag.write_pointcloud("/teach_map/cloud", t0, map_frame, allp[:, :3], allp[:, 3:])
            for t, Tk in zip(stamps, T, strict=True):
                bag.write_tf(int(t), [(map_frame, base_frame, Tk)])
            if origin is not None:
                llh = enu_to_geodetic(T[:, :3, 3], *origin)
                for t, (lat, lon, alt) in zip(stamps, llh, strict=True):
                    bag.write_navsatfix("/teach_map/fix", int(t), base_frame, lat, lon, alt)
            return dict(bag.message_counts)


def route_geojson(db: str | os.PathLike[str], geo_origin: GeoOrigin) -> dict[str, Any]:
    """The teach path as an RFC 7946 FeatureCollection: a LineString of the teach vertices
    ([lon, lat, alt] positions: degrees WGS84, metres above the ellipsoid) with the route's
    properties, and Points for its start and end."""
    from virtr.core.geo import enu_to_geodetic

    origin = _check_origin(geo_origin)
    with GraphStore.open(db) as g:
        _, stamps, T = g.vertex_poses("teach")
        md = g.metadata
        n_sub = len(g.submap_vertex_ids())
    llh = enu_to_geodetic(T[:, :3, 3], *origin)
    coords = [[float(lon), float(lat), float(alt)] for lat, lon, alt in llh]
    props = {
        "name": md.get("route"),
        "site": md.get("site"),
        "length_m": md.get("route_length_m"),
        "num_vertices": len(T),
        "num_submaps": n_sub,
        "start_stamp_ns": int(stamps[0]),
        "end_stamp_ns": int(stamps[-1]),
        "created": md.get("created"),
        "cloud_sha256": md.get("cloud_sha256"),
        "geo_origin_lat_lon_alt": list(origin),
        "altitude": "metres above the WGS84 ellipsoid",
    }
    point = {"type": "Feature", "geometry": {"type": "Point"}}
    return {
        "type": "FeatureCollection",
        "features": [
            {
                "type": "Feature",
                "geometry": {"type": "LineString", "coordinates": coords},
                "properties": props,
            },
            {
                **point,
                "geometry": {"type": "Point", "coordinates": coords[0]},
                "properties": {"name": "start"},
            },
            {
                **point,
                "geometry": {"type": "Point", "coordinates": coords[-1]},
                "properties": {"name": "end"},
            },
        ],
    }


def export_geojson(
    db: str | os.PathLike[str], out_path: str | os.PathLike[str], geo_origin: GeoOrigin
) -> Path:
    """Write :func:`route_geojson` to ``out_path`` (atomically); returns the path."""
    from virtr.io.atomic import write_json

    return write_json(out_path, route_geojson(db, geo_origin))
