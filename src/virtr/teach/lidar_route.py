"""Write a route whose map is a LiDAR's: teach path, ``lidar_map.ply`` and its teach map.

An LT&R teach (driven in the twin, or from recorded scans) and a route re-taught by
``virtr correct`` all leave the same files in ``SITE/routes/<name>``: the teach path (and its
sidecar), the map cloud as ``lidar_map.ply`` and ``graph.sqlite`` with ``map_source: lidar``
(so repeats localize in the metric mode), plus, in the twin, the route's true path under
``SITE/truth/routes/<name>``. :func:`write_lidar_route` writes them in that order, the teach
map recording the hashes of what it was made from.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from virtr.core.types import TeachPath
from virtr.graph.config import AssociationConfig


def write_lidar_route(
    site: Path,
    route_name: str,
    teach: TeachPath,
    cloud_m: np.ndarray,
    association: AssociationConfig,
    provenance: dict[str, Any],
    sources: tuple[str, ...],
    true_path: TeachPath | None = None,
    true_what: str = "",
    metadata: dict[str, Any] | None = None,
) -> tuple[dict[str, Path], Any]:
    """Write the route's files (module docstring).

    Args:
        teach: the teach path, map frame.
        cloud_m: (M, 3) the map cloud, map frame, metres.
        association: vertices and submaps of the teach map.
        provenance: the teach path's provenance (``created_by`` names the writer).
        sources: the site's sources the teach map is derived from (with ``teach_path``, its
            hash taken once the path is written).
        true_path: twin only: where the route truly lies (None: no truth written).
        true_what: what the true path is, in words.
        metadata: more values for the teach map's metadata.

    Returns:
        ``{"teach_path", "lidar_map", "graph"[, "true_path"]}`` paths, and the teach map's
        report.
    """
    from virtr.graph.association import build_teach_map
    from virtr.graph.routes import route_graph_path
    from virtr.io.atomic import sha256_file
    from virtr.io.ply import write_cloud_ply
    from virtr.io.provenance import record as provenance_record
    from virtr.io.site import site_geo_origin_or_none
    from virtr.repeat.truthframe import true_teach_path_file
    from virtr.teach.pathfile import write_teach_path
    from virtr.teach.pilot import route_dir

    out = route_dir(site, route_name)
    files = {
        "teach_path": out / "teach_path.csv",
        "lidar_map": out / "lidar_map.ply",
        "graph": route_graph_path(site, route_name),
    }
    write_teach_path(files["teach_path"], teach, site=site.name, provenance=provenance)
    if true_path is not None:
        files["true_path"] = true_teach_path_file(site, route_name)
        write_teach_path(
            files["true_path"],
            true_path,
            site=site.name,
            provenance={"created_by": provenance.get("created_by", ""), "what": true_what},
        )
    write_cloud_ply(files["lidar_map"], np.asarray(cloud_m, dtype=np.float32))
    origin = site_geo_origin_or_none(site)
    report = build_teach_map(
        teach,
        cloud_m,
        files["graph"],
        association,
        cloud_sha256=sha256_file(files["lidar_map"]),
        site=site.name,
        route=route_name,
        metadata={
            "map_source": "lidar",
            **(metadata or {}),
            "derived_from": provenance_record(site, sources, route_name),
            **({"geo_origin": origin} if origin else {}),
        },
    )
    return files, report
