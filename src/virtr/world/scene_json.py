"""JSON round trip of scene descriptions, markers and pedestrians (plain dicts and lists)."""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from virtr.core.errors import DataError
from virtr.world.model import GeoOrigin, Marker, Pedestrian
from virtr.world.scene import OBJECT_TYPES, Region, SceneDescription, SnowSpec, TerrainSpec


def _tuplify(v: Any) -> Any:
    if isinstance(v, list):
        return tuple(_tuplify(x) for x in v)
    return v


def _obj_to_dict(o: Any) -> dict:
    d = {"kind": o.kind}
    d.update(dataclasses.asdict(o))
    return d


def _obj_from_dict(d: dict) -> Any:
    cls = OBJECT_TYPES.get(d.get("kind", ""))
    if cls is None:
        raise DataError(
            f"unknown scene object kind {d.get('kind')!r}; valid: {sorted(OBJECT_TYPES)}"
        )
    return cls(**{k: _tuplify(v) for k, v in d.items() if k != "kind"})


def marker_to_dict(m: Marker) -> dict:
    """JSON-ready dict of a marker."""
    return {
        "marker_id": int(m.marker_id),
        "position_m": np.asarray(m.position_m, dtype=float).tolist(),
        "route_arc_length_m": float(m.route_arc_length_m),
        "lateral_offset_m": float(m.lateral_offset_m),
        "size_m": float(m.size_m),
    }


def marker_from_dict(d: dict) -> Marker:
    """Inverse of :func:`marker_to_dict`."""
    return Marker(
        marker_id=int(d["marker_id"]),
        position_m=np.asarray(d["position_m"], dtype=np.float64),
        route_arc_length_m=float(d["route_arc_length_m"]),
        lateral_offset_m=float(d["lateral_offset_m"]),
        size_m=float(d["size_m"]),
    )


def pedestrian_to_dict(p: Pedestrian) -> dict:
    """JSON-ready dict of a pedestrian."""
    d = dataclasses.asdict(p)
    d["path_xy_m"] = np.asarray(p.path_xy_m, dtype=float).tolist()
    return d


def pedestrian_from_dict(d: dict) -> Pedestrian:
    """Inverse of :func:`pedestrian_to_dict`."""
    kw = dict(d)
    kw["path_xy_m"] = np.asarray(kw["path_xy_m"], dtype=np.float64)
    return Pedestrian(**kw)


def scene_to_dict(scene: SceneDescription) -> dict:
    """JSON-ready dict of a scene description (inverse: :func:`scene_from_dict`)."""
    t = scene.terrain
    terrain = dataclasses.asdict(t)
    return {
        "name": scene.name,
        "seed": int(scene.seed),
        "geo_origin": dataclasses.asdict(scene.geo_origin),
        "extent_xy_m": [float(v) for v in scene.extent_xy_m],
        "terrain": terrain,
        "objects": [_obj_to_dict(o) for o in scene.objects],
        "route_xy_m": np.asarray(scene.route_xy_m, dtype=float).tolist(),
        "route_closed": bool(scene.route_closed),
        "free_car_slots": [list(s) for s in scene.free_car_slots],
        "markers": [marker_to_dict(m) for m in scene.markers],
        "pedestrians": [pedestrian_to_dict(p) for p in scene.pedestrians],
        "changes": scene.changes,
        "notes": scene.notes,
    }


def scene_from_dict(d: dict) -> SceneDescription:
    """Rebuild a :class:`SceneDescription` from :func:`scene_to_dict` output.

    Raises:
        DataError: a key is missing or a value has the wrong form.
    """
    try:
        td = dict(d["terrain"])
        td["regions"] = tuple(
            Region(**{k: _tuplify(v) for k, v in r.items()}) for r in td["regions"]
        )
        td["snow"] = SnowSpec(**td["snow"])
        td["bumps"] = _tuplify(td["bumps"])
        td["grade_xy"] = _tuplify(td["grade_xy"])
        return SceneDescription(
            name=d["name"],
            seed=int(d["seed"]),
            geo_origin=GeoOrigin(**d["geo_origin"]),
            extent_xy_m=tuple(d["extent_xy_m"]),
            terrain=TerrainSpec(**td),
            objects=tuple(_obj_from_dict(o) for o in d["objects"]),
            route_xy_m=np.asarray(d["route_xy_m"], dtype=np.float64).reshape(-1, 2),
            route_closed=bool(d["route_closed"]),
            free_car_slots=tuple(tuple(s) for s in d["free_car_slots"]),
            markers=tuple(marker_from_dict(m) for m in d["markers"]),
            pedestrians=tuple(pedestrian_from_dict(p) for p in d["pedestrians"]),
            changes=dict(d["changes"]),
            notes=dict(d["notes"]),
        )
    except (KeyError, TypeError, ValueError) as exc:
        raise DataError(
            f"scene description is incomplete or malformed ({type(exc).__name__}: {exc}); "
            "regenerate the world with `virtr world --preset NAME --out SITE`"
        ) from None
