"""Two-view stereo of the ``mvs`` backend: views from a COLMAP model, pairs, SGBM depth maps.

Conventions: a :class:`View` holds an undistorted, resized photo and its pinhole intrinsics in
the OpenCV pixel convention (centre of the upper-left pixel at (0, 0)); COLMAP's principal
point (upper-left pixel centre at (0.5, 0.5)) is shifted by -0.5 px when read. Camera frame
x right, y down, z forward; ``X_cam = R_cam_site @ X_site + t_cam_site`` (metres, site ENU:
virtr's SfM writes the model already georegistered).

:func:`pair_depth` is the two-view step: rectify the pair onto a common image plane parallel
to its baseline (:func:`rectify`, Fusiello's construction: any layout, horizontal, vertical or
diagonal, becomes OpenCV's left/right one; a pair stepping along the optical axis is refused),
run ``StereoSGBM`` over the disparity range of the shared sparse points' depths widened by
``MvsConfig.depth_stretch``, with SGBM's unmatched left border padded off, and map the
disparity back to a depth map on the reference view's own pixel grid.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from virtr.core.errors import DataError, InputError
from virtr.reconstruct.mvs_config import MvsConfig

_DIST = {  # COLMAP camera model -> (fx, fy, cx, cy indices, OpenCV distortion indices)
    "SIMPLE_PINHOLE": ((0, 0, 1, 2), ()),
    "PINHOLE": ((0, 1, 2, 3), ()),
    "SIMPLE_RADIAL": ((0, 0, 1, 2), (3,)),
    "RADIAL": ((0, 0, 1, 2), (3, 4)),
    "OPENCV": ((0, 1, 2, 3), (4, 5, 6, 7)),
    "FULL_OPENCV": ((0, 1, 2, 3), (4, 5, 6, 7, 8, 9, 10, 11)),
}


@dataclass
class View:
    """One registered photo, ready for stereo.

    Attributes:
        name: image file name.
        K: (3, 3) float64 pinhole intrinsics of ``rgb`` (OpenCV pixel convention), pixels.
        R_cam_site: (3, 3) float64 rotation site -> camera.
        t_cam_site: (3,) float64 translation, metres.
        rgb: (H, W, 3) uint8 undistorted, resized photo.
        texture: (H, W) uint8 contrast-normalised grey image that SGBM matches.
        point_ids: (P,) int64 ids of the sparse 3D points the image observes.
    """

    name: str
    K: np.ndarray
    R_cam_site: np.ndarray
    t_cam_site: np.ndarray
    rgb: np.ndarray
    texture: np.ndarray
    point_ids: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))

    @property
    def centre_m(self) -> np.ndarray:
        """(3,) camera centre in the site frame, metres."""
        return -self.R_cam_site.T @ self.t_cam_site

    @property
    def shape(self) -> tuple[int, int]:
        """(H, W) pixels."""
        return self.rgb.shape[:2]


def camera_intrinsics(model: str, params: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(3, 3) K in the OpenCV pixel convention and the OpenCV distortion vector of a COLMAP camera.

    Raises:
        DataError: an unsupported (e.g. fisheye) camera model.
    """
    if model not in _DIST:
        raise DataError(
            f"the mvs backend supports the COLMAP camera models {sorted(_DIST)}, not {model}; "
            "re-run SfM with SfmConfig(camera_model='SIMPLE_RADIAL') or undistort the photos"
        )
    (ifx, ify, icx, icy), idist = _DIST[model]
    p = np.asarray(params, np.float64)
    K = np.array([[p[ifx], 0, p[icx] - 0.5], [0, p[ify], p[icy] - 0.5], [0, 0, 1.0]])
    dist = np.zeros(max(4, len(idist)))
    dist[: len(idist)] = p[list(idist)]
    return K, dist


def normalise_texture(rgb: np.ndarray, sigma_px: float) -> np.ndarray:
    """(H, W) uint8 grey image with local mean removed and local contrast equalised.

    ``(g - mean_sigma(g)) / sqrt(var_sigma(g) + 0.5^2)`` clipped to +-3 std and mapped to
    0..255; ``sigma_px`` 0 returns the plain grey image.
    """
    import cv2

    g = cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY)
    if sigma_px <= 0:
        return g
    g = g.astype(np.float32)
    hp = g - cv2.GaussianBlur(g, (0, 0), sigma_px)
    sd = np.sqrt(cv2.GaussianBlur(hp * hp, (0, 0), sigma_px) + 0.25)
    return np.clip(128.0 + 42.0 * hp / sd, 0, 255).astype(np.uint8)


def load_view(rec, image, images_dir: Path, config: MvsConfig) -> View:
    """A :class:`View` of one registered pycolmap image: read, resize, undistort, normalise.

    Raises:
        DataError: the photo is missing or unreadable.
    """
    import cv2

    path = images_dir / image.name
    bgr = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if bgr is None:
        raise DataError(f"cannot read {path}, an image of SITE/sfm; restore SITE/images")
    cam = rec.cameras[image.camera_id]
    K, dist = camera_intrinsics(cam.model.name, cam.params)
    H0, W0 = bgr.shape[:2]
    if (cam.width, cam.height) != (W0, H0):
        raise DataError(
            f"{path} is {W0} x {H0} px but its SfM camera is {cam.width} x {cam.height}; "
            "the photos changed after SfM: re-run SfM"
        )
    s = config.image_scale
    W, H = max(16, round(W0 * s)), max(16, round(H0 * s))
    sx, sy = W / W0, H / H0
    if (W, H) != (W0, H0):
        bgr = cv2.resize(bgr, (W, H), interpolation=cv2.INTER_AREA)
    # scale in the continuous (COLMAP) convention, then back to OpenCV's
    Ks = K.copy()
    Ks[0, 0], Ks[1, 1] = K[0, 0] * sx, K[1, 1] * sy
    Ks[0, 2], Ks[1, 2] = (K[0, 2] + 0.5) * sx - 0.5, (K[1, 2] + 0.5) * sy - 0.5
    if np.any(dist != 0):
        bgr = cv2.undistort(bgr, Ks, dist, None, Ks)
    rgb = cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)
    pose = image.cam_from_world()
    ids = [p.point3D_id for p in image.points2D if p.has_point3D()]
    return View(
        name=image.name,
        K=Ks,
        R_cam_site=np.asarray(pose.rotation.matrix(), np.float64),
        t_cam_site=np.asarray(pose.translation, np.float64),
        rgb=rgb,
        texture=normalise_texture(rgb, config.local_contrast_sigma_px),
        point_ids=np.unique(np.asarray(ids, np.int64)),
    )


@dataclass(frozen=True)
class PairChoice:
    """Stereo partners and check views of each view (indices into the view list)."""

    partners: list[list[int]]
    """Per view, the views it is rectified against (best first)."""

    neighbours: list[list[int]]
    """Per view, the views its depths are checked in: its partners, then the views within
    ``max_view_angle_deg`` sharing the most sparse points."""

    angle_deg: dict[tuple[int, int], float]
    """Median triangulation angle of each chosen pair's shared points, degrees."""


def choose_pairs(views: list[View], xyz_by_id: dict[int, np.ndarray], config: MvsConfig):
    """Pick stereo partners from the sparse co-visibility (shared points, angle, view angle).

    A pair qualifies with >= ``min_shared_points`` shared points, a median triangulation angle
    in [min, max], optical axes within ``max_view_angle_deg`` and a baseline within
    ``max_baseline_tilt_deg`` of both image planes (not forward motion); its score is
    ``shared * min(1, angle / 10 deg)``. The check views of a view are its partners, then
    the views within ``max_view_angle_deg`` by shared points. Returns a :class:`PairChoice`.
    """
    from scipy import sparse

    ids = np.unique(np.concatenate([v.point_ids for v in views] + [np.zeros(0, np.int64)]))
    rows = np.concatenate([np.full(len(v.point_ids), i) for i, v in enumerate(views)])
    cols = np.searchsorted(ids, np.concatenate([v.point_ids for v in views]))
    P = np.array([xyz_by_id[int(k)] for k in ids]).reshape(-1, 3)
    A = sparse.csr_matrix((np.ones(len(rows)), (rows, cols)), shape=(len(views), len(ids)))
    shared = (A @ A.T).toarray()
    np.fill_diagonal(shared, 0)
    axes = np.array([v.R_cam_site[2] for v in views])
    partners, neighbours, angles = [], [], {}
    cos_max = np.cos(np.radians(config.max_view_angle_deg))
    for i, vi in enumerate(views):
        order = [j for j in np.argsort(-shared[i], kind="stable") if shared[i, j] > 0]
        scored = []
        for j in order[: 4 * config.check_views]:
            if shared[i, j] < config.min_shared_points:
                break
            view_angle = np.degrees(np.arccos(np.clip(axes[i] @ axes[j], -1, 1)))
            if view_angle > config.max_view_angle_deg:
                continue
            if baseline_tilt_deg(vi, views[j]) > config.max_baseline_tilt_deg:
                continue
            common = np.intersect1d(vi.point_ids, views[j].point_ids, assume_unique=True)
            X = P[np.searchsorted(ids, common)]
            a = X - vi.centre_m
            b = X - views[j].centre_m
            cos = np.sum(a * b, 1) / (np.linalg.norm(a, axis=1) * np.linalg.norm(b, axis=1))
            ang = float(np.degrees(np.median(np.arccos(np.clip(cos, -1, 1)))))
            if config.min_triangulation_angle_deg <= ang <= config.max_triangulation_angle_deg:
                scored.append((shared[i, j] * min(1.0, ang / 10.0), int(j), ang))
        scored.sort(key=lambda s: -s[0])
        partners.append([j for _, j, _ in scored[: config.pairs_per_view]])
        # check views: the partners, then similar viewpoints by shared points (a view from a
        # very different direction rarely has a depth for the same pixel)
        similar = [int(j) for j in order if axes[i] @ axes[j] >= cos_max and j not in partners[i]]
        neighbours.append((partners[i] + similar)[: config.check_views])
        for _, j, ang in scored[: config.pairs_per_view]:
            angles[(i, j)] = ang
    return PairChoice(partners, neighbours, angles)


def _sgbm(config: MvsConfig, width_px: int, min_disp: int, num_disp: int):
    import cv2

    scale = width_px / 500.0  # block size and speckle window are set for ~500 px wide images
    bs = max(3, int(round(config.sgbm_block_size * scale)) | 1)
    modes = {"sgbm": cv2.STEREO_SGBM_MODE_SGBM, "3way": cv2.STEREO_SGBM_MODE_SGBM_3WAY,
             "hh": cv2.STEREO_SGBM_MODE_HH, "hh4": cv2.STEREO_SGBM_MODE_HH4}  # fmt: skip
    return cv2.StereoSGBM_create(
        minDisparity=min_disp,
        numDisparities=num_disp,
        blockSize=bs,
        P1=int(config.sgbm_p1 * bs * bs),
        P2=int(config.sgbm_p2 * bs * bs),
        disp12MaxDiff=1,
        preFilterCap=31,
        uniquenessRatio=config.sgbm_uniqueness_ratio,
        speckleWindowSize=int(round(60 * scale * scale)),
        speckleRange=2,
        mode=modes[config.sgbm_mode],
    )


def _pad_left(img: np.ndarray, columns: int) -> np.ndarray:
    """``img`` with ``columns`` black columns added on its left (SGBM's unmatched border)."""
    import cv2

    return cv2.copyMakeBorder(img, 0, 0, columns, 0, cv2.BORDER_CONSTANT, value=0)


MAX_RECTIFIED_SIZE = 2.5
"""A rectified image is at most this many times the photo's larger side along each axis (a
pair near ``max_baseline_tilt_deg`` stretches the view's far corners)."""


@dataclass(frozen=True)
class Rectification:
    """A common image plane for two views, parallel to their baseline (Fusiello et al., "A
    compact algorithm for rectification of stereo pairs", 2000).

    Its x axis runs along the baseline from the reference view to the partner, its z axis is
    the mean of the two optical axes made orthogonal to it, so a point at rectified depth Z
    has disparity ``x_ref - x_partner = shift / Z`` on the same row of both images.

    Attributes:
        R_rect_site: (3, 3) rotation site -> rectified camera.
        K: (3, 3) pinhole intrinsics of both rectified images, pixels.
        size: (W, H) of the rectified images, pixels.
        shift: focal length times baseline, pixel metres.
    """

    R_rect_site: np.ndarray
    K: np.ndarray
    size: tuple[int, int]
    shift: float

    def rotation_from(self, v: View) -> np.ndarray:
        """(3, 3) rotation from view ``v``'s camera frame to the rectified frame."""
        return self.R_rect_site @ v.R_cam_site.T

    def warp(self, v: View, image: np.ndarray) -> np.ndarray:
        """``image`` (on ``v``'s pixel grid) resampled onto the rectified grid (0 outside)."""
        import cv2

        mx, my = cv2.initUndistortRectifyMap(
            v.K, None, self.rotation_from(v), self.K, self.size, cv2.CV_32FC1
        )
        return cv2.remap(image, mx, my, cv2.INTER_LINEAR, borderValue=0)


def baseline_tilt_deg(vi: View, vj: View) -> float:
    """The larger angle, degrees, between the baseline and either view's image plane: 0 for
    a sideways step, 90 for a step along the optical axis (forward motion, whose epipole lies
    in the image and cannot be rectified)."""
    b = vj.centre_m - vi.centre_m
    b = b / max(float(np.linalg.norm(b)), 1e-12)
    s = max(abs(float(b @ vi.R_cam_site[2])), abs(float(b @ vj.R_cam_site[2])))
    return float(np.degrees(np.arcsin(min(1.0, s))))


def rectify(vi: View, vj: View) -> Rectification:
    """The :class:`Rectification` of reference view ``vi`` and partner ``vj``; its image
    spans the reference view's pixels (at most :data:`MAX_RECTIFIED_SIZE` times its size).

    Raises:
        InputError: the two views share a centre (no baseline).
    """
    b = vj.centre_m - vi.centre_m
    baseline = float(np.linalg.norm(b))
    if not baseline > 1e-9:
        raise InputError(f"views {vi.name} and {vj.name} share a centre: no stereo baseline")
    x = b / baseline
    z = vi.R_cam_site[2] + vj.R_cam_site[2]
    y = np.cross(z, x)
    if not np.linalg.norm(y) > 1e-9:  # mean axis along the baseline: take vi's own
        y = np.cross(vi.R_cam_site[2], x)
    y /= np.linalg.norm(y)
    R = np.stack([x, y, np.cross(x, y)])
    f = float(np.mean([vi.K[0, 0], vi.K[1, 1], vj.K[0, 0], vj.K[1, 1]]))
    H, W = vi.shape
    uv1 = np.array([[0, 0, 1], [W - 1, 0, 1], [0, H - 1, 1], [W - 1, H - 1, 1]], np.float64)
    rays = (R @ vi.R_cam_site.T @ np.linalg.inv(vi.K) @ uv1.T).T
    rays = rays[rays[:, 2] > 1e-6]
    xy = f * rays[:, :2] / rays[:, 2:3]
    centre = f * (R @ vi.R_cam_site[2])[:2] / max(float(R[2] @ vi.R_cam_site[2]), 1e-6)
    half = MAX_RECTIFIED_SIZE * max(H, W) / 2.0
    lo = np.maximum(xy.min(axis=0) if len(xy) else centre - half, centre - half)
    hi = np.minimum(xy.max(axis=0) if len(xy) else centre + half, centre + half)
    size = tuple(int(v) for v in np.ceil(hi - lo).astype(int) + 1)
    K = np.array([[f, 0.0, -lo[0]], [0.0, f, -lo[1]], [0.0, 0.0, 1.0]])
    return Rectification(R, K, (size[0], size[1]), f * baseline)


def refine_disparity(
    left: np.ndarray, right: np.ndarray, disp: np.ndarray, iterations: int = 2, window: int = 7
) -> np.ndarray:
    """Sub-pixel refinement of an SGBM disparity map by 1D Lucas-Kanade on the image pair.

    SGBM's parabola fit pulls disparities towards whole pixels ("pixel locking", up to
    ~0.25 px); here each valid disparity d (``left(x) = right(x - d)``) is moved by
    ``-sum(e g) / sum(g^2)`` over a ``window`` box, with ``e = left - right(x - d)`` and ``g``
    the x-gradient of the warped right image, ``iterations`` times; steps are capped at 1 px.
    Pixels whose window has no gradient keep their disparity. Returns float32 (0 = invalid).
    """
    import cv2

    L = cv2.GaussianBlur(left.astype(np.float32), (0, 0), 0.8)
    Rt = cv2.GaussianBlur(right.astype(np.float32), (0, 0), 0.8)
    G = cv2.Sobel(Rt, cv2.CV_32F, 1, 0, ksize=3) / 8.0
    H, W = disp.shape
    xs, ys = np.meshgrid(np.arange(W, dtype=np.float32), np.arange(H, dtype=np.float32))
    valid = disp > 0
    d = disp.copy()
    for _ in range(iterations):
        mx = xs - d
        Rw = cv2.remap(Rt, mx, ys, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
        Gw = cv2.remap(G, mx, ys, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
        e = (L - Rw) * valid
        Gw = Gw * valid
        num = cv2.boxFilter(e * Gw, -1, (window, window), normalize=False)
        den = cv2.boxFilter(Gw * Gw, -1, (window, window), normalize=False)
        step = np.where(den > 1e-3 * window * window, -num / np.maximum(den, 1e-12), 0.0)
        d = np.where(valid, d + np.clip(step, -1.0, 1.0), 0.0).astype(np.float32)
    return d


def pair_depth(
    vi: View, vj: View, shared_xyz_m: np.ndarray, config: MvsConfig
) -> tuple[np.ndarray, dict]:
    """Depth map of view ``vi`` from stereo with ``vj``.

    Args:
        vi, vj: reference and partner views (same image size).
        shared_xyz_m: (P, 3) sparse points both observe, site frame; they set the disparity
            search range.
        config: SGBM parameters and caps.

    Returns:
        (H, W) float32 depth along vi's optical axis, metres (0 = no estimate), on vi's pixel
        grid; and facts of the pair (disparity range, valid share, rectification layout).
    """
    import cv2

    H, W = vi.shape
    tilt = baseline_tilt_deg(vi, vj)
    info = {"baseline_m": float(np.linalg.norm(vj.centre_m - vi.centre_m)), "tilt_deg": tilt}
    if tilt > config.max_baseline_tilt_deg:
        return np.zeros((H, W), np.float32), dict(info, valid=0.0, reason="forward motion")
    rect = rectify(vi, vj)
    left, right = rect.warp(vi, vi.texture), rect.warp(vj, vj.texture)
    R1 = rect.rotation_from(vi)
    shift = rect.shift  # f * baseline; disparity d = x_left - x_right = shift / Z_rect
    # disparity range: the shared sparse points' depths widened by depth_stretch, 2 px pad
    z_rect = (rect.R_rect_site @ (np.asarray(shared_xyz_m).reshape(-1, 3) - vi.centre_m).T)[2]
    z_rect = z_rect[z_rect > 0]
    info["rectified_size"] = list(rect.size)
    if len(z_rect) < 5:
        return np.zeros((H, W), np.float32), dict(info, valid=0.0, reason="no sparse range")
    z_near, z_far = np.percentile(z_rect, [1, 99])
    lo = shift / (z_far * (1.0 + config.depth_stretch)) - 2.0
    hi = shift / (z_near * (1.0 - config.depth_stretch)) + 2.0
    min_disp = max(0, int(np.floor(lo)))
    num_disp = int(min(max(16, int(np.ceil((hi - min_disp) / 16.0)) * 16), config.max_disparities))
    if min_disp >= left.shape[1]:
        return np.zeros((H, W), np.float32), dict(info, valid=0.0, reason="disparity > width")
    # SGBM leaves its first min + num columns without a disparity: pad them on, crop them off
    # (else a pair with a disparity range near the image width, such as a forward view's
    # 12-100 m, keeps few pixels)
    pad = min_disp + num_disp
    sgbm = _sgbm(config, W, min_disp, num_disp)
    disp = sgbm.compute(_pad_left(left, pad), _pad_left(right, pad))[:, pad:]
    disp = disp.astype(np.float32) / 16.0
    # a pixel matched into the padding (x - d < 0) has no partner in the right image
    disp[(disp < min_disp) | (disp > np.arange(disp.shape[1], dtype=np.float32))] = 0.0
    if config.subpixel_iterations:
        disp = refine_disparity(left, right, disp, config.subpixel_iterations)
    # each pixel of vi -> its rectified position; sample the disparity there
    U, V = np.meshgrid(np.arange(W, dtype=np.float64), np.arange(H, dtype=np.float64))
    uv1 = np.stack([U, V, np.ones_like(U)], axis=-1).reshape(-1, 3)
    rays = uv1 @ (R1 @ np.linalg.inv(vi.K)).T  # rectified-frame rays with z_cam = 1
    pr = rays @ rect.K.T
    mapx = (pr[:, 0] / pr[:, 2]).reshape(H, W).astype(np.float32)
    mapy = (pr[:, 1] / pr[:, 2]).reshape(H, W).astype(np.float32)
    valid = (disp > 0).astype(np.float32)
    dval = cv2.remap(disp, mapx, mapy, cv2.INTER_LINEAR, borderValue=0)
    full = cv2.remap(valid, mapx, mapy, cv2.INTER_LINEAR, borderValue=0) > 0.999
    near = cv2.remap(disp, mapx, mapy, cv2.INTER_NEAREST, borderValue=0)
    ok = full & (np.abs(dval - near) < 1.0) & (dval > 0)
    rz = rays[:, 2].reshape(H, W)
    ok &= rz > 1e-6  # a ray behind the rectified camera has no rectified pixel
    depth = np.zeros((H, W), np.float32)
    depth[ok] = (shift / dval[ok]) / rz[ok]
    info.update(valid=float(ok.mean()), min_disparity=min_disp, num_disparities=num_disp)
    return depth, info
