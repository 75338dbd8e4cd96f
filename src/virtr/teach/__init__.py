"""Virtual teach: teach-path files and importers, the waypoint pilot, traversability, marks.

One call each::

    result = teach_route("SITE", "loop")                     # default route of a twin
    result = teach_route("SITE", "r1", "waypoints.geojson", PilotConfig(marker_offset_m=1.0))
    path = read_path("teach_path.csv")                       # native, reference CSV, TUM, bag
    path = import_bag("drive_bag", topic="/odom", T_map_r0=T0)
    write_teach_path("SITE/routes/r1/teach_path.csv", path, site="SITE")

Importing the package is cheap; MuJoCo, SciPy and rosbags load only when used.
"""

from __future__ import annotations

import importlib
from typing import Any

_EXPORTS = {
    "PathCheckConfig": "virtr.teach.pathfile",
    "write_teach_path": "virtr.teach.pathfile",
    "read_teach_path": "virtr.teach.pathfile",
    "read_teach_path_meta": "virtr.teach.pathfile",
    "write_reference_csv": "virtr.teach.pathfile",
    "read_reference_csv": "virtr.teach.pathfile",
    "write_tum": "virtr.teach.pathfile",
    "read_tum": "virtr.teach.pathfile",
    "import_bag": "virtr.teach.bagimport",
    "read_path": "virtr.teach.bagimport",
    "read_waypoints": "virtr.teach.waypoints",
    "read_points": "virtr.teach.waypoints",
    "plan_route": "virtr.teach.plan",
    "TraversabilityConfig": "virtr.teach.traversability",
    "TraversabilityIssue": "virtr.teach.traversability",
    "TraversabilityReport": "virtr.teach.traversability",
    "check_route": "virtr.teach.traversability",
    "check_poses": "virtr.teach.traversability",
    "VirtualRuler": "virtr.teach.ruler",
    "virtual_ruler": "virtr.teach.ruler",
    "write_virtual_ruler": "virtr.teach.ruler",
    "read_virtual_ruler": "virtr.teach.ruler",
    "PilotConfig": "virtr.teach.pilot",
    "TeachResult": "virtr.teach.pilot",
    "teach_route": "virtr.teach.pilot",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    if name in _EXPORTS:
        return getattr(importlib.import_module(_EXPORTS[name]), name)
    raise AttributeError(f"module 'virtr.teach' has no attribute {name!r}")
