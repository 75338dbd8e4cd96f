"""A MuJoCo height field built from the world's :class:`~virtr.world.model.Heightfield`.

MuJoCo's conventions (MJCF reference, ``asset/hfield`` and ``geom type="hfield"``):

- ``size = (radius_x, radius_y, elevation_z, base_z)``. The grid spans ``[-radius_x,
  radius_x] x [-radius_y, radius_y]`` around the geom's position, its ``ncol`` samples along x
  and ``nrow`` samples along y sitting exactly on those bounds, so sample spacing is
  ``2 radius_x / (ncol - 1)``. We therefore use ``radius = (n - 1) * resolution_m / 2`` and put
  the geom at the centre of the grid of cell centres: MuJoCo vertex (r, c) then coincides with
  Heightfield cell (r, c).
- Elevation data are normalised to [0, 1] and scaled by ``elevation_z``; the surface is at
  ``geom_z + elevation_z * data``. We put the geom at ``z_min`` and use ``elevation_z =
  z_max - z_min`` (a tiny positive value for flat ground), so heights are exact in metres.
- ``base_z`` is the depth of the solid slab below ``z_min`` (it keeps contacts one-sided).
- ``mjModel.hfield_data`` is row-major with row 0 at ``-radius_y`` (the smallest y), which is
  Heightfield's own order (rows along +y, columns along +x); the XML ``elevation`` attribute
  would be flipped (top row first), so we fill ``hfield_data`` after compiling instead, which
  also keeps big grids out of the XML string.
- Between samples MuJoCo splits each cell into two triangles (prisms), so heights agree with
  :meth:`Heightfield.sample` (bilinear) at the samples and within the cell's curvature between.

Example:
    >>> import numpy as np
    >>> from virtr.world.model import Heightfield
    >>> z = np.zeros((5, 9)); z[2, 4] = 1.0
    >>> t = TerrainSpec.from_heightfield(
    ...     Heightfield(np.array([10.0, 20.0]), 0.5, z, z))
    >>> t.size, t.pos_m
    ((2.0, 1.0, 1.0, 1.0), (12.0, 21.0, 0.0))
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from virtr.world.model import Heightfield

_MIN_ELEVATION_M = 1e-3


@dataclass(frozen=True)
class TerrainSpec:
    """Everything MuJoCo needs for the terrain height field, in its own conventions.

    Attributes:
        nrow: number of samples along map y (Heightfield rows).
        ncol: number of samples along map x (Heightfield columns).
        size: (radius_x, radius_y, elevation_z, base_z) in metres, MuJoCo order.
        pos_m: map-frame position of the hfield geom: grid centre in xy, ``z_min`` in z.
        data01: (nrow * ncol,) float32 normalised heights in [0, 1], row 0 = smallest y.
    """

    nrow: int
    ncol: int
    size: tuple[float, float, float, float]
    pos_m: tuple[float, float, float]
    data01: np.ndarray

    @classmethod
    def from_heightfield(cls, heightfield: Heightfield, base_z_m: float = 1.0) -> TerrainSpec:
        """Terrain from ``heightfield.surface_z_m`` (obstacles included as height).

        Args:
            heightfield: the world's grid; rows along +y, columns along +x.
            base_z_m: thickness of the solid slab below the lowest sample, metres.
        """
        z = np.asarray(heightfield.surface_z_m, dtype=np.float64)
        nrow, ncol = z.shape
        z_min, z_max = float(z.min()), float(z.max())
        elevation = max(z_max - z_min, _MIN_ELEVATION_M)
        res = float(heightfield.resolution_m)
        rx, ry = (ncol - 1) * res / 2.0, (nrow - 1) * res / 2.0
        x0, y0 = (float(v) for v in heightfield.origin_xy_m)
        data01 = ((z - z_min) / elevation).astype(np.float32).ravel()
        return cls(
            nrow=nrow,
            ncol=ncol,
            size=(rx, ry, elevation, float(base_z_m)),
            pos_m=(x0 + rx, y0 + ry, z_min),
            data01=data01,
        )

    def asset_mjcf(self, name: str = "terrain") -> str:
        """The ``<hfield>`` asset element (data left at zero; see :meth:`upload`)."""
        s = " ".join(f"{v:.12g}" for v in self.size)
        return f'<hfield name="{name}" nrow="{self.nrow}" ncol="{self.ncol}" size="{s}"/>'

    def geom_mjcf(
        self,
        friction: float = 0.01,
        solref: tuple[float, ...] = (0.02, 1.0),
        solimp: tuple[float, ...] = (0.9, 0.95, 0.001),
        name: str = "terrain",
    ) -> str:
        """The world ``<geom type="hfield">`` element (contype 1, conaffinity 2).

        MuJoCo combines friction by the maximum of the two geoms, so a small terrain value
        lets the tyre and hull friction of the robot decide; solref/solimp are averaged, so
        give the tyre's values to keep the tyre contact as specified.
        """
        p = " ".join(f"{v:.12g}" for v in self.pos_m)
        sr = " ".join(f"{v:.9g}" for v in solref)
        si = " ".join(f"{v:.9g}" for v in solimp)
        return (
            f'<geom name="{name}" type="hfield" hfield="{name}" pos="{p}" contype="1" '
            f'conaffinity="2" condim="3" friction="{friction:.6g} 0.005 0.0001" solref="{sr}" '
            f'solimp="{si}" rgba="0.45 0.5 0.4 1"/>'
        )

    def upload(self, model: object, name: str = "terrain") -> None:
        """Write the normalised heights into a compiled ``mujoco.MjModel``'s hfield_data."""
        import mujoco

        hid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_HFIELD, name)
        adr = int(model.hfield_adr[hid])
        model.hfield_data[adr : adr + self.nrow * self.ncol] = self.data01
