"""The in-memory ground-truth world: mesh, heightfield, geo origin, default route, markers."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from virtr.core.errors import InputError


@dataclass(frozen=True)
class WorldMesh:
    """A coloured, labelled triangle mesh in the map frame (site ENU, metres).

    Attributes:
        vertices_m: (V, 3) float64 positions.
        triangles: (F, 3) int32 vertex indices, counter-clockwise seen from outside.
        vertex_colors: (V, 3) uint8 RGB.
        triangle_labels: (F,) uint8 :class:`virtr.core.labels.SemanticLabel` values.
    """

    vertices_m: np.ndarray
    triangles: np.ndarray
    vertex_colors: np.ndarray
    triangle_labels: np.ndarray

    def __post_init__(self) -> None:
        V, F = len(self.vertices_m), len(self.triangles)
        if np.shape(self.vertices_m) != (V, 3) or np.shape(self.triangles) != (F, 3):
            raise InputError("WorldMesh needs (V, 3) vertices and (F, 3) triangles")
        if np.shape(self.vertex_colors) != (V, 3) or np.shape(self.triangle_labels) != (F,):
            raise InputError("WorldMesh needs (V, 3) colours and (F,) labels")

    @property
    def num_triangles(self) -> int:
        """Number of triangles F."""
        return len(self.triangles)


@dataclass(frozen=True)
class Heightfield:
    """A regular grid of heights over the map's xy plane.

    Cell (row r, column c) is centred at ``origin_xy_m + (c, r) * resolution_m``: rows run along
    +y, columns along +x.

    Attributes:
        origin_xy_m: (2,) map-frame xy of the centre of cell (0, 0), metres.
        resolution_m: cell size, metres.
        ground_z_m: (H, W) height of the bare drivable ground (terrain, road, curbs), metres.
        surface_z_m: (H, W) height of the top surface including obstacles (buildings, cars,
            trees, fences, poles) as height; what a physics engine drives on.
    """

    origin_xy_m: np.ndarray
    resolution_m: float
    ground_z_m: np.ndarray
    surface_z_m: np.ndarray

    def __post_init__(self) -> None:
        g = np.asarray(self.ground_z_m)
        if g.ndim != 2 or g.shape[0] < 2 or g.shape[1] < 2:
            raise InputError(
                f"heightfield must be at least 2 x 2 cells, got shape {g.shape}; "
                "give a positive world extent"
            )
        if np.shape(self.surface_z_m) != g.shape:
            raise InputError("ground_z_m and surface_z_m must have the same shape")
        if not self.resolution_m > 0:
            raise InputError(f"heightfield resolution must be > 0 m, got {self.resolution_m}")
        if not (np.all(np.isfinite(g)) and np.all(np.isfinite(self.surface_z_m))):
            raise InputError("heightfield contains NaN or inf heights")

    @property
    def shape(self) -> tuple[int, int]:
        """(H, W) rows by columns."""
        return tuple(np.shape(self.ground_z_m))  # type: ignore[return-value]

    @property
    def extent_xy_m(self) -> np.ndarray:
        """(4,) xmin, ymin, xmax, ymax of the cell centres, metres."""
        H, W = self.shape
        x0, y0 = self.origin_xy_m
        return np.array(
            [x0, y0, x0 + (W - 1) * self.resolution_m, y0 + (H - 1) * self.resolution_m]
        )

    def contains(self, xy_m: np.ndarray) -> np.ndarray:
        """(N,) bool: query points (N, 2) lie inside the grid."""
        xy = np.atleast_2d(xy_m)
        e = self.extent_xy_m
        return (xy[:, 0] >= e[0]) & (xy[:, 0] <= e[2]) & (xy[:, 1] >= e[1]) & (xy[:, 1] <= e[3])

    def sample(self, xy_m: np.ndarray, which: str = "ground") -> np.ndarray:
        """(N,) bilinear heights at query points (N, 2); outside the grid the edge is held.

        Args:
            which: ``"ground"`` for bare ground, ``"surface"`` for the top including obstacles.
        """
        grid = self.ground_z_m if which == "ground" else self.surface_z_m
        xy = np.atleast_2d(np.asarray(xy_m, dtype=np.float64))
        H, W = self.shape
        c = np.clip((xy[:, 0] - self.origin_xy_m[0]) / self.resolution_m, 0, W - 1)
        r = np.clip((xy[:, 1] - self.origin_xy_m[1]) / self.resolution_m, 0, H - 1)
        c0 = np.minimum(np.floor(c).astype(int), W - 2)
        r0 = np.minimum(np.floor(r).astype(int), H - 2)
        fc, fr = c - c0, r - r0
        z00, z01 = grid[r0, c0], grid[r0, c0 + 1]
        z10, z11 = grid[r0 + 1, c0], grid[r0 + 1, c0 + 1]
        return (1 - fr) * ((1 - fc) * z00 + fc * z01) + fr * ((1 - fc) * z10 + fc * z11)


@dataclass(frozen=True)
class Marker:
    """A small painted ground marking beside a route (the paper's evaluation method).

    Attributes:
        marker_id: index along the route.
        position_m: (3,) centre of the mark in the map frame.
        route_arc_length_m: where along the default route it was placed.
        lateral_offset_m: signed offset from the route, + to the left.
        size_m: edge length of the square mark.
    """

    marker_id: int
    position_m: np.ndarray
    route_arc_length_m: float
    lateral_offset_m: float
    size_m: float


@dataclass(frozen=True)
class Pedestrian:
    """A person walking back and forth along a polyline (repeat-day change), an upright cylinder.

    Attributes:
        path_xy_m: (K, 2) polyline walked in the map frame, K >= 2.
        speed_mps: walking speed.
        radius_m: cylinder radius.
        height_m: cylinder height above the ground.
        phase_s: time offset of the walk at t = 0.
    """

    path_xy_m: np.ndarray
    speed_mps: float = 1.2
    radius_m: float = 0.25
    height_m: float = 1.75
    phase_s: float = 0.0

    def position_at(self, t_s: np.ndarray | float) -> np.ndarray:
        """(..., 2) xy position at times ``t_s`` (seconds): ping-pong along the polyline."""
        p = np.asarray(self.path_xy_m, dtype=np.float64)
        s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(p, axis=0), axis=1))])
        L = max(s[-1], 1e-9)
        d = np.mod((np.asarray(t_s, dtype=np.float64) + self.phase_s) * self.speed_mps, 2 * L)
        d = np.where(d > L, 2 * L - d, d)
        return np.stack([np.interp(d, s, p[:, 0]), np.interp(d, s, p[:, 1])], axis=-1)


@dataclass(frozen=True)
class GeoOrigin:
    """WGS84 origin of the local ENU map frame (degrees, metres above the ellipsoid)."""

    lat_deg: float
    lon_deg: float
    alt_m: float


@dataclass(frozen=True)
class World:
    """A complete ground-truth world of the twin.

    Attributes:
        name: preset name.
        seed: the seed it was generated with.
        mesh: coloured, labelled triangle mesh.
        heightfield: drivable ground and top surface.
        geo_origin: WGS84 origin of the map frame.
        extent_xy_m: (4,) xmin, ymin, xmax, ymax of the modelled area, metres.
        default_route_xy_m: (N, 2) waypoints of the preset's default route in the map frame.
        markers: ground markings placed along the route.
        pedestrians: moving people (repeat-day change); not part of the static mesh, sensors
            add them at the time of each measurement.
        changes: description of repeat-day changes applied (empty for the teach-day world).
        metadata: further JSON-ready facts (counts of objects, route length, ...).
    """

    name: str
    seed: int
    mesh: WorldMesh
    heightfield: Heightfield
    geo_origin: GeoOrigin
    extent_xy_m: np.ndarray
    default_route_xy_m: np.ndarray
    markers: tuple[Marker, ...] = ()
    pedestrians: tuple[Pedestrian, ...] = ()
    changes: dict = field(default_factory=dict)
    metadata: dict = field(default_factory=dict)
