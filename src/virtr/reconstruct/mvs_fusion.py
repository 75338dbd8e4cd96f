"""Depth-map fusion of the ``mvs`` backend: pair merging, multi-view consistency, voxel merge.

Depth maps are (H, W) float32 metres along the optical axis of their view (0 = no estimate),
on the view's own pixel grid (OpenCV pixel convention: pixel (i, j) centred at (i, j)); points
are in the site frame (ENU, metres).

Example:
    >>> import numpy as np
    >>> acc = VoxelAccumulator(voxel_m=0.1)
    >>> acc.add(np.array([[0.01, 0, 0], [0.03, 0, 0], [1.0, 0, 0]]), np.zeros((3, 3), np.uint8))
    >>> pts, rgb, _ = acc.result()
    >>> pts.round(3).tolist()
    [[0.02, 0.0, 0.0], [1.0, 0.0, 0.0]]
"""

from __future__ import annotations

import numpy as np

_BITS = 21
_HALF = 1 << (_BITS - 1)


def combine_depths(depths: list[np.ndarray], rel_tol: float) -> np.ndarray:
    """One depth map from a view's pair depth maps: their mean where all valid ones agree.

    A pixel with estimates that differ from their median by more than ``rel_tol`` (relative)
    gets 0 (no estimate); a pixel with a single estimate keeps it.
    """
    if len(depths) == 1:
        return depths[0]
    D = np.stack(depths).astype(np.float32)
    D[D <= 0] = np.nan
    with np.errstate(all="ignore"):
        import warnings

        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            med = np.nanmedian(D, axis=0)
            agree = np.all(np.isnan(D) | (np.abs(D - med) <= rel_tol * med), axis=0)
            out = np.nanmean(D, axis=0)
    out[~agree | ~np.isfinite(out)] = 0.0
    return out.astype(np.float32)


def backproject(depth: np.ndarray, K: np.ndarray, R_cam_site: np.ndarray, t_cam_site: np.ndarray):
    """Site-frame points of a depth map's valid pixels.

    Returns:
        (N, 3) float64 points (metres), (N,) flat pixel indices into the (H, W) map, and
        (N,) float64 depths.
    """
    H, W = depth.shape
    idx = np.flatnonzero(depth > 0)
    z = depth.ravel()[idx].astype(np.float64)
    u, v = idx % W, idx // W
    x = (u - K[0, 2]) / K[0, 0] * z
    y = (v - K[1, 2]) / K[1, 1] * z
    X_cam = np.column_stack([x, y, z])
    return (X_cam - t_cam_site) @ R_cam_site, idx, z


def consistency_filter(
    depth_i: np.ndarray,
    view_i,
    others: list[tuple[np.ndarray, object]],
    rel_tol: float,
    min_consistent: int,
):
    """Keep the pixels of ``depth_i`` that >= ``min_consistent`` other views agree with.

    Each valid pixel's 3D point is projected into every other view ``(depth_j, view_j)``
    (views have ``K``, ``R_cam_site``, ``t_cam_site``); view j agrees when its depth map at
    the nearest pixel is within ``rel_tol`` (relative) of the point's depth in view j. A kept
    point is moved along view i's ray by the mean depth ratio of the agreeing views (a cheap
    multi-view average).

    Returns:
        (M, 3) float64 kept site-frame points, (M,) flat pixel indices into depth_i, (M,) int
        number of agreeing views, and the number of valid pixels before filtering.
    """
    X, idx, z = backproject(depth_i, view_i.K, view_i.R_cam_site, view_i.t_cam_site)
    count = np.zeros(len(X), np.int32)
    ratio_sum = np.zeros(len(X))
    for depth_j, vj in others:
        Hj, Wj = depth_j.shape
        Xj = X @ vj.R_cam_site.T + vj.t_cam_site
        zj = Xj[:, 2]
        front = zj > 1e-6
        with np.errstate(divide="ignore", invalid="ignore"):
            u = np.rint(vj.K[0, 0] * Xj[:, 0] / zj + vj.K[0, 2])
            v = np.rint(vj.K[1, 1] * Xj[:, 1] / zj + vj.K[1, 2])
        inside = front & (u >= 0) & (u < Wj) & (v >= 0) & (v < Hj)
        k = np.flatnonzero(inside)
        dj = depth_j[v[k].astype(np.intp), u[k].astype(np.intp)]
        ok = (dj > 0) & (np.abs(dj - zj[k]) <= rel_tol * zj[k])
        count[k[ok]] += 1
        ratio_sum[k[ok]] += dj[ok] / zj[k[ok]]
    keep = count >= min_consistent
    scale = (1.0 + ratio_sum[keep]) / (1.0 + count[keep])
    C = -view_i.R_cam_site.T @ view_i.t_cam_site
    Xk = C + (X[keep] - C) * scale[:, None]
    return Xk, idx[keep], count[keep], len(X)


class VoxelAccumulator:
    """Merges points into ``voxel_m`` cubes: mean position, colour and viewing direction.

    Points are buffered and merged in batches (``batch_points``), so memory stays near the
    size of the merged cloud. Voxel indices must fit 21 bits per axis (+-52 km at 5 cm).
    """

    def __init__(self, voxel_m: float, batch_points: int = 4_000_000) -> None:
        self.voxel_m = float(voxel_m)
        self.batch_points = int(batch_points)
        self._buf: list[tuple[np.ndarray, np.ndarray, np.ndarray | None]] = []
        self._nbuf = 0
        self._keys = np.zeros(0, np.int64)
        self._sums = np.zeros((0, 9))  # xyz, rgb, view dir
        self._count = np.zeros(0, np.int64)
        self.num_added = 0

    def add(self, points_m: np.ndarray, rgb: np.ndarray, view_dirs: np.ndarray | None = None):
        """Add (N, 3) site-frame points, (N, 3) uint8 colours, optional (N, 3) unit vectors
        from the points towards the camera that saw them."""
        self._buf.append((np.asarray(points_m, np.float64), np.asarray(rgb), view_dirs))
        self._nbuf += len(points_m)
        self.num_added += len(points_m)
        if self._nbuf >= self.batch_points:
            self._flush()

    def _flush(self) -> None:
        if not self._buf:
            return
        P = np.concatenate([b[0] for b in self._buf])
        C = np.concatenate([b[1] for b in self._buf]).astype(np.float64)
        D = np.concatenate(
            [b[2] if b[2] is not None else np.zeros((len(b[0]), 3)) for b in self._buf]
        )
        self._buf, self._nbuf = [], 0
        q = np.floor(P / self.voxel_m).astype(np.int64) + _HALF
        keys = (q[:, 0] << (2 * _BITS)) | (q[:, 1] << _BITS) | q[:, 2]
        keys = np.concatenate([self._keys, keys])
        sums = np.concatenate([self._sums, np.hstack([P, C, D])])
        count = np.concatenate([self._count, np.ones(len(P), np.int64)])
        self._keys, inv = np.unique(keys, return_inverse=True)
        n = len(self._keys)
        self._sums = np.column_stack(
            [np.bincount(inv, weights=sums[:, c], minlength=n) for c in range(9)]
        )
        self._count = np.bincount(inv, weights=count, minlength=n).astype(np.int64)

    def __len__(self) -> int:
        self._flush()
        return len(self._keys)

    def result(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(V, 3) float64 mean points, (V, 3) uint8 mean colours, (V, 3) float32 mean view
        directions (zero where none were given), one per occupied voxel."""
        self._flush()
        s, n = self._sums, np.maximum(self._count, 1)[:, None].astype(np.float64)
        pts = s[:, :3] / n
        rgb = np.clip(np.rint(s[:, 3:6] / n), 0, 255).astype(np.uint8)
        d = s[:, 6:9]
        norm = np.linalg.norm(d, axis=1, keepdims=True)
        dirs = np.where(norm > 1e-9, d / np.maximum(norm, 1e-12), 0.0).astype(np.float32)
        return pts, rgb, dirs


def oriented_normals(
    points_m: np.ndarray, view_dirs: np.ndarray, radius_m: float, max_nn: int = 30
) -> np.ndarray:
    """(N, 3) float32 unit normals by local PCA (Open3D), each turned towards its viewing
    direction (towards +z where none is known)."""
    import open3d as o3d

    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.asarray(points_m, np.float64)))
    pcd.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=radius_m, max_nn=max_nn))
    n = np.asarray(pcd.normals, dtype=np.float32)
    ref = np.where(np.linalg.norm(view_dirs, axis=1, keepdims=True) > 0, view_dirs, [0, 0, 1])
    n[np.sum(n * ref, axis=1) < 0] *= -1.0
    return n
