"""A COLMAP model from known camera poses and depth maps (RTK-posed photos, or the twin's truth).

:func:`write_posed_model` writes what :func:`virtr.reconstruct.mvs.run_mvs` reads from SITE/sfm
without running SfM: one PINHOLE camera, the images with their poses, and sparse points sampled
from the depth maps on a pixel grid, each observed in every image where it is visible (its
depth there agrees within 1 %). The sparse points only steer pair selection and disparity
ranges. Used by the tests and by the benchmark's fixed-pose diagnostic.

Example:
    >>> import numpy as np, tempfile, pathlib
    >>> from virtr.sensors.camera import PinholeCamera
    >>> cam = PinholeCamera.from_fov(60.0, 40, 30)
    >>> T = np.tile(np.eye(4), (2, 1, 1)); T[:, :3, :3] = np.diag([1.0, -1, -1])
    >>> T[:, 2, 3] = 10.0; T[1, 0, 3] = 1.0
    >>> z = np.full((2, 30, 40), 10.0)
    >>> d = pathlib.Path(tempfile.mkdtemp()) / "sfm"
    >>> n = write_posed_model(d, ["a.jpg", "b.jpg"], T, cam, z, stride_px=5)
    >>> n > 20
    True
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from virtr.core.errors import InputError
from virtr.sensors.camera import PinholeCamera


def write_posed_model(
    sfm_dir: str | os.PathLike[str],
    names: list[str],
    T_site_cam: np.ndarray,
    camera: PinholeCamera,
    depth_z_m: np.ndarray,
    stride_px: int = 16,
) -> int:
    """Write a COLMAP .bin model into ``sfm_dir``; returns the number of sparse points.

    Args:
        names: image file names (as in SITE/images).
        T_site_cam: (N, 4, 4) camera poses, OpenCV/COLMAP camera frame -> site frame.
        camera: the shared intrinsics (COLMAP pixel convention, see PinholeCamera).
        depth_z_m: (N, H, W) depth along each camera's optical axis, metres (0 / inf = none).
        stride_px: pixel spacing of the sparse-point grid in each image.
    """
    import pycolmap

    T = np.asarray(T_site_cam, np.float64)
    Z = np.asarray(depth_z_m, np.float64)
    N, H, W = Z.shape
    if len(names) != N or T.shape != (N, 4, 4) or (camera.width_px, camera.height_px) != (W, H):
        raise InputError("names, T_site_cam (N, 4, 4) and depth_z_m (N, H, W) must match")
    Z = np.where(np.isfinite(Z) & (Z > 0), Z, 0.0)
    R = T[:, :3, :3].transpose(0, 2, 1)  # cam <- site
    t = -np.einsum("nij,nj->ni", R, T[:, :3, 3])
    obs: list[list[np.ndarray]] = [[] for _ in range(N)]  # per image: (u, v) rows
    tracks: list[list[tuple[int, int]]] = []
    points: list[np.ndarray] = []
    g = np.arange(stride_px // 2, W, stride_px), np.arange(stride_px // 2, H, stride_px)
    for i in range(N):
        u, v = (a.ravel() for a in np.meshgrid(*g))
        z = Z[i, v, u]
        k = z > 0
        uv = np.c_[u[k] + 0.5, v[k] + 0.5]
        X = (T[i, :3, :3] @ camera.unproject(uv, z[k]).T).T + T[i, :3, 3]
        seen = np.zeros((len(X), N), bool)
        pix = np.zeros((len(X), N, 2))
        for j in range(N):
            Xj = X @ R[j].T + t[j]
            p = camera.project(Xj)
            inside = camera.in_image(p)
            ci, ri = np.floor(p[inside]).astype(int).T
            zj = Z[j, ri, ci]
            ok = np.zeros(len(X), bool)
            ok[inside] = (zj > 0) & (np.abs(zj - Xj[inside, 2]) < 0.01 * zj)
            seen[:, j], pix[:, j] = ok, np.nan_to_num(p)
        for m in np.flatnonzero(seen.sum(axis=1) >= 2):
            track = []
            for j in np.flatnonzero(seen[m]):
                track.append((int(j), len(obs[j])))
                obs[j].append(pix[m, j])
            tracks.append(track)
            points.append(X[m])
    rec = pycolmap.Reconstruction()
    cam = pycolmap.Camera(
        model="PINHOLE", width=W, height=H, camera_id=1,
        params=[camera.fx, camera.fy, camera.cx, camera.cy],
    )  # fmt: skip
    rec.add_camera_with_trivial_rig(cam)
    for i, name in enumerate(names):
        pts2d = [pycolmap.Point2D(np.asarray(p, np.float64)) for p in obs[i]]
        im = pycolmap.Image(name=name, points2D=pts2d, camera_id=1, image_id=i + 1)
        pose = pycolmap.Rigid3d(pycolmap.Rotation3d(R[i]), t[i])
        rec.add_image_with_trivial_frame(im, pose)
    for X, track in zip(points, tracks, strict=True):
        tr = pycolmap.Track()
        for j, idx in track:
            tr.add_element(j + 1, idx)
        rec.add_point3D(np.asarray(X, np.float64), tr)
    out = Path(sfm_dir)
    out.mkdir(parents=True, exist_ok=True)
    rec.write(str(out))
    return len(points)
