"""graph: the teach map of a route (pose graph + submaps in SQLite) and path association.

Sits above core and io only. Public API:

- :func:`build_teach_map` path + cloud -> ``SITE/routes/<name>/graph.sqlite`` (``virtr map``)
- :class:`GraphStore` read vertices, edges, submaps, metadata; append repeat runs
- :func:`check_source` is the map built from the site's cloud as it is now?
- :func:`list_routes`, :func:`route_info`, :func:`delete_route` (``virtr route ...``)
- :func:`export_mcap`, :func:`export_geojson` for Foxglove/RViz and GIS
"""

from virtr.graph.association import build_teach_map
from virtr.graph.config import AssociationConfig
from virtr.graph.export import export_geojson, export_mcap, route_geojson
from virtr.graph.routes import (
    GRAPH_FILE,
    delete_route,
    list_routes,
    route_dir,
    route_graph_path,
    route_info,
)
from virtr.graph.store import GraphStore, MapWriter, check_source
from virtr.graph.types import Edge, TeachMapReport

__all__ = [
    "GRAPH_FILE",
    "AssociationConfig",
    "Edge",
    "GraphStore",
    "MapWriter",
    "TeachMapReport",
    "build_teach_map",
    "check_source",
    "delete_route",
    "export_geojson",
    "export_mcap",
    "list_routes",
    "route_dir",
    "route_geojson",
    "route_graph_path",
    "route_info",
]
