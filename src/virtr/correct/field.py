"""A smooth displacement field over the ground plane: how a reconstruction bends a metric frame.

A reconstruction from photos is a metric world bent by a smooth, low-frequency drift (and a
scale): a point ``p`` of a metric frame lies at ``q = p + d(p_xy)`` in the reconstruction. The
field ``d`` is stored on a regular xy grid of nodes (spacing ``h``), each holding a 3-D
displacement, and is bilinear between them: ``d(p) = B(p_xy) @ values`` with ``B`` the (P, N)
sparse matrix of bilinear weights. Outside the grid the nearest edge value holds.

:meth:`DisplacementField.inverse` takes reconstruction points back into the metric frame
(``p = q - d(p)`` by fixed-point iteration, a contraction while ``|grad d| < 1``), and
:meth:`DisplacementField.heading_offset_rad` gives how much the field turns a direction at a
point, so that a pose taught in the reconstruction can be re-expressed in the metric frame.

Example:
    >>> import numpy as np
    >>> grid = FieldGrid.covering(np.array([[0.0, 0.0], [20.0, 10.0]]), spacing_m=5.0)
    >>> f = DisplacementField(grid, np.zeros((grid.num_nodes, 3)))
    >>> f.values[:, 0] = 0.01 * grid.node_xy_m()[:, 0]  # a 1 % stretch along x
    >>> q = np.array([[10.0, 5.0, 0.0]])
    >>> bool(np.allclose(f.displacement(q), [[0.1, 0.0, 0.0]]))
    True
    >>> bool(np.allclose(f.inverse(q + f.displacement(q)), q, atol=1e-9))
    True
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.sparse as sp

from virtr.core.errors import DataError, InputError

FIELD_FORMAT = "virtr.displacement_field/1"


@dataclass(frozen=True)
class FieldGrid:
    """A regular xy grid of field nodes.

    Attributes:
        origin_xy_m: (2,) xy of node (0, 0), metres.
        spacing_m: node spacing, metres, > 0.
        shape: (nx, ny) nodes along x and y, each >= 2.
    """

    origin_xy_m: np.ndarray
    spacing_m: float
    shape: tuple[int, int]

    def __post_init__(self) -> None:
        if not self.spacing_m > 0:
            raise InputError(f"FieldGrid.spacing_m must be > 0, got {self.spacing_m}")
        if len(self.shape) != 2 or min(self.shape) < 2:
            raise InputError(f"FieldGrid.shape must be (nx >= 2, ny >= 2), got {self.shape}")

    @classmethod
    def covering(cls, xy_m: np.ndarray, spacing_m: float, margin_m: float = 0.0) -> FieldGrid:
        """The grid of ``spacing_m`` that covers (P, 2) points plus ``margin_m`` all round."""
        xy = np.asarray(xy_m, dtype=np.float64).reshape(-1, 2)
        if len(xy) == 0 or not np.isfinite(xy).all():
            raise InputError("FieldGrid.covering needs at least one finite xy point")
        lo = xy.min(axis=0) - margin_m
        n = np.floor((xy.max(axis=0) + margin_m - lo) / spacing_m).astype(int) + 2
        return cls(lo, float(spacing_m), (int(max(n[0], 2)), int(max(n[1], 2))))

    @property
    def num_nodes(self) -> int:
        """nx * ny."""
        return self.shape[0] * self.shape[1]

    def node_xy_m(self) -> np.ndarray:
        """(N, 2) node positions, metres, node k = i * ny + j."""
        i, j = np.meshgrid(np.arange(self.shape[0]), np.arange(self.shape[1]), indexing="ij")
        return self.origin_xy_m + self.spacing_m * np.column_stack([i.ravel(), j.ravel()])

    def _cells(self, xy_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Cell indices (P, 2) and fractions (P, 2) in [0, 1] of points, clamped to the grid."""
        g = (np.asarray(xy_m, dtype=np.float64).reshape(-1, 2) - self.origin_xy_m) / self.spacing_m
        hi = np.array(self.shape) - 1
        g = np.clip(g, 0.0, hi)
        cell = np.minimum(np.floor(g).astype(np.int64), hi - 1)
        return cell, g - cell

    def basis(self, xy_m: np.ndarray) -> sp.csr_matrix:
        """(P, N) sparse bilinear weights of (P, 2) points (each row sums to 1)."""
        cell, f = self._cells(xy_m)
        ny = self.shape[1]
        rows = np.tile(np.arange(len(cell)), 4)
        cols, vals = [], []
        for di in (0, 1):
            for dj in (0, 1):
                cols.append((cell[:, 0] + di) * ny + cell[:, 1] + dj)
                vals.append((f[:, 0] if di else 1 - f[:, 0]) * (f[:, 1] if dj else 1 - f[:, 1]))
        return sp.csr_matrix(
            (np.concatenate(vals), (rows, np.concatenate(cols))), shape=(len(cell), self.num_nodes)
        )

    def basis_gradient(self, xy_m: np.ndarray) -> tuple[sp.csr_matrix, sp.csr_matrix]:
        """(P, N) sparse d/dx and d/dy of the bilinear weights, 1 / m (inside the grid)."""
        cell, f = self._cells(xy_m)
        ny, h = self.shape[1], self.spacing_m
        rows = np.tile(np.arange(len(cell)), 4)
        cols, gx, gy = [], [], []
        for di in (0, 1):
            for dj in (0, 1):
                cols.append((cell[:, 0] + di) * ny + cell[:, 1] + dj)
                wy = f[:, 1] if dj else 1 - f[:, 1]
                wx = f[:, 0] if di else 1 - f[:, 0]
                gx.append((1.0 if di else -1.0) * wy / h)
                gy.append((1.0 if dj else -1.0) * wx / h)
        c = np.concatenate(cols)
        shape = (len(cell), self.num_nodes)
        return (
            sp.csr_matrix((np.concatenate(gx), (rows, c)), shape=shape),
            sp.csr_matrix((np.concatenate(gy), (rows, c)), shape=shape),
        )

    def first_differences(self) -> sp.csr_matrix:
        """(R, N) sparse differences of node values between neighbours along x and y: zero
        for a constant field, so a prior on them penalizes local strain."""
        idx = np.arange(self.num_nodes).reshape(self.shape)
        blocks = []
        for a, b in ((idx[:-1], idx[1:]), (idx[:, :-1], idx[:, 1:])):
            a, b = a.ravel(), b.ravel()
            k = np.arange(len(a))
            blocks.append(
                sp.csr_matrix(
                    (np.r_[-np.ones(len(a)), np.ones(len(a))], (np.r_[k, k], np.r_[a, b])),
                    shape=(len(a), self.num_nodes),
                )
            )
        return sp.vstack(blocks).tocsr()

    def second_differences(self) -> sp.csr_matrix:
        """(R, N) sparse second differences of node values along x, y and across (x sqrt 2):
        zero for an affine field, so a prior on them penalizes bending, not scale or shift."""
        idx = np.arange(self.num_nodes).reshape(self.shape)
        blocks = []
        for a, b, c in ((idx[:-2], idx[1:-1], idx[2:]), (idx[:, :-2], idx[:, 1:-1], idx[:, 2:])):
            a, b, c = a.ravel(), b.ravel(), c.ravel()
            k = np.arange(len(a))
            blocks.append(
                sp.csr_matrix(
                    (np.r_[np.ones(len(a)), -2 * np.ones(len(a)), np.ones(len(a))],
                     (np.r_[k, k, k], np.r_[a, b, c])),
                    shape=(len(a), self.num_nodes),
                )
            )  # fmt: skip
        corners = (idx[:-1, :-1], idx[1:, :-1], idx[:-1, 1:], idx[1:, 1:])
        a, b, c, e = (x.ravel() for x in corners)
        k = np.arange(len(a))
        s = np.sqrt(2.0) * np.ones(len(a))
        blocks.append(
            sp.csr_matrix(
                (np.r_[s, -s, -s, s], (np.r_[k, k, k, k], np.r_[a, b, c, e])),
                shape=(len(a), self.num_nodes),
            )
        )
        return sp.vstack(blocks).tocsr()


@dataclass
class DisplacementField:
    """The field's node values on its grid (module docstring).

    Attributes:
        grid: where the nodes are.
        values: (N, 3) displacement (dx, dy, dz) at each node, metres.
    """

    grid: FieldGrid
    values: np.ndarray

    def __post_init__(self) -> None:
        self.values = np.asarray(self.values, dtype=np.float64)
        if self.values.shape != (self.grid.num_nodes, 3):
            raise InputError(
                f"DisplacementField.values must be ({self.grid.num_nodes}, 3), "
                f"got {self.values.shape}"
            )

    def displacement(self, points_m: np.ndarray) -> np.ndarray:
        """(P, 3) displacement at (P, 3) metric-frame points, metres."""
        p = np.asarray(points_m, dtype=np.float64).reshape(-1, 3)
        return self.grid.basis(p[:, :2]) @ self.values

    def apply(self, points_m: np.ndarray) -> np.ndarray:
        """(P, 3) reconstruction-frame points of (P, 3) metric-frame points."""
        p = np.asarray(points_m, dtype=np.float64).reshape(-1, 3)
        return p + self.displacement(p)

    def inverse(self, points_recon_m: np.ndarray, iterations: int = 30) -> np.ndarray:
        """(P, 3) metric-frame points that the field takes to (P, 3) reconstruction points."""
        q = np.asarray(points_recon_m, dtype=np.float64).reshape(-1, 3)
        p = q.copy()
        for _ in range(iterations):
            p_next = q - self.displacement(p)
            if np.abs(p_next - p).max(initial=0.0) < 1e-10:
                return p_next
            p = p_next
        return p

    def jacobian_xy(self, points_m: np.ndarray) -> np.ndarray:
        """(P, 2, 2) d(dx, dy) / d(x, y) at (P, 3) metric-frame points (dimensionless)."""
        p = np.asarray(points_m, dtype=np.float64).reshape(-1, 3)
        gx, gy = self.grid.basis_gradient(p[:, :2])
        v = self.values[:, :2]
        return np.stack([gx @ v, gy @ v], axis=2)

    def heading_offset_rad(self, points_m: np.ndarray, yaw_recon_rad: np.ndarray) -> np.ndarray:
        """(P,) yaw to add to a heading ``yaw_recon_rad`` (P,) seen in the reconstruction at
        the reconstruction point of each (P, 3) metric point, to get the metric heading."""
        yaw = np.asarray(yaw_recon_rad, dtype=np.float64).reshape(-1)
        F = np.eye(2) + self.jacobian_xy(points_m)
        u_recon = np.column_stack([np.cos(yaw), np.sin(yaw)])
        u_metric = np.linalg.solve(F, u_recon[:, :, None])[:, :, 0]
        offset = np.arctan2(u_metric[:, 1], u_metric[:, 0]) - yaw
        return (offset + np.pi) % (2 * np.pi) - np.pi

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form (read back by :meth:`from_dict`)."""
        return {
            "format": FIELD_FORMAT,
            "origin_xy_m": self.grid.origin_xy_m.tolist(),
            "spacing_m": self.grid.spacing_m,
            "shape": list(self.grid.shape),
            "values_m": np.round(self.values, 6).tolist(),
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> DisplacementField:
        """The field :meth:`to_dict` wrote.

        Raises:
            DataError: another format, or values that do not fit the grid.
        """
        if d.get("format") != FIELD_FORMAT:
            raise DataError(
                f"not a displacement field ({d.get('format')!r}, expected {FIELD_FORMAT!r})"
            )
        try:
            grid = FieldGrid(
                np.asarray(d["origin_xy_m"], dtype=np.float64),
                float(d["spacing_m"]),
                (int(d["shape"][0]), int(d["shape"][1])),
            )
            return cls(grid, np.asarray(d["values_m"], dtype=np.float64))
        except (KeyError, TypeError, ValueError, InputError) as e:
            raise DataError(f"displacement field is malformed: {e}") from None
