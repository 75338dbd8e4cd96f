"""Pinhole camera model (no distortion) in the OpenCV / COLMAP convention.

Camera frame ``cam``: x right, y down, z forward (along the optical axis), metres. This is the
convention of OpenCV and COLMAP, *not* REP-103; a camera pose in the map frame is a 4x4
``T_map_cam`` whose rotation columns are the camera's x (right), y (down) and z (forward) axes
expressed in the map frame (site ENU), and whose translation is the optical centre in metres.

Pixel coordinates ``(u, v)`` are continuous, u to the right, v down, in pixels, with COLMAP's
convention that the *centre* of the upper-left pixel is (0.5, 0.5) and the image spans
[0, width] x [0, height]; pixel (column i, row j) is centred at (i + 0.5, j + 0.5). A camera
whose principal point is the image centre therefore has ``cx = width / 2``, and its
intrinsics can be written to a COLMAP ``PINHOLE`` model (fx, fy, cx, cy) unchanged.

Example:
    >>> import numpy as np
    >>> cam = PinholeCamera.from_fov(84.0, 960, 540)
    >>> round(cam.fx, 3), cam.cx, cam.cy
    (533.094, 480.0, 270.0)
    >>> p = np.array([[0.3, -0.2, 4.0]])
    >>> bool(np.allclose(cam.unproject(cam.project(p), depth_m=4.0), p))
    True
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from virtr.core.errors import InputError

FILM_35MM_WIDTH_MM = 36.0
"""Width of a 35 mm film frame, for the 35 mm-equivalent focal length (width based)."""


@dataclass(frozen=True)
class PinholeCamera:
    """An ideal pinhole camera (square or rectangular pixels, no distortion).

    Attributes:
        width_px: image width W in pixels (> 0).
        height_px: image height H in pixels (> 0).
        fx: focal length along x (columns), pixels.
        fy: focal length along y (rows), pixels.
        cx: principal point x, pixels (COLMAP convention: image centre is ``W / 2``).
        cy: principal point y, pixels (image centre is ``H / 2``).
    """

    width_px: int
    height_px: int
    fx: float
    fy: float
    cx: float
    cy: float

    def __post_init__(self) -> None:
        if int(self.width_px) != self.width_px or int(self.height_px) != self.height_px:
            raise InputError("camera width_px and height_px must be whole numbers of pixels")
        if self.width_px <= 0 or self.height_px <= 0:
            raise InputError(
                f"camera image size must be positive, got {self.width_px} x {self.height_px} px"
            )
        vals = (self.fx, self.fy, self.cx, self.cy)
        if not all(math.isfinite(v) for v in vals) or self.fx <= 0 or self.fy <= 0:
            raise InputError(
                f"camera fx, fy must be finite and > 0 and cx, cy finite, got {vals}; "
                "build it with PinholeCamera.from_fov(hfov_deg, width_px, height_px)"
            )

    @classmethod
    def from_fov(cls, hfov_deg: float, width_px: int, height_px: int) -> PinholeCamera:
        """A camera with square pixels, the principal point at the image centre and the given
        horizontal field of view (degrees, in (0, 180))."""
        if not (0.0 < hfov_deg < 180.0):
            raise InputError(f"horizontal field of view must be in (0, 180) deg, got {hfov_deg}")
        if width_px <= 0 or height_px <= 0:
            raise InputError(f"camera image size must be positive, got {width_px} x {height_px}")
        f = (width_px / 2.0) / math.tan(math.radians(hfov_deg) / 2.0)
        return cls(int(width_px), int(height_px), f, f, width_px / 2.0, height_px / 2.0)

    @property
    def K(self) -> np.ndarray:
        """(3, 3) float64 intrinsic matrix ``[[fx, 0, cx], [0, fy, cy], [0, 0, 1]]``."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @property
    def hfov_deg(self) -> float:
        """Horizontal field of view in degrees (principal point assumed central)."""
        return math.degrees(2.0 * math.atan(self.width_px / (2.0 * self.fx)))

    @property
    def vfov_deg(self) -> float:
        """Vertical field of view in degrees (principal point assumed central)."""
        return math.degrees(2.0 * math.atan(self.height_px / (2.0 * self.fy)))

    @property
    def focal_length_35mm(self) -> float:
        """35 mm-equivalent focal length in mm, width based: ``36 * fx / W``."""
        return FILM_35MM_WIDTH_MM * self.fx / self.width_px

    def project(self, points_cam_m: np.ndarray) -> np.ndarray:
        """Pixel coordinates of points in the camera frame.

        Args:
            points_cam_m: (N, 3) or (3,) points in the camera frame (x right, y down, z forward),
                metres.

        Returns:
            (N, 2) float64 ``(u, v)`` pixels; NaN for points with z <= 0 (behind the camera).
            Points outside the image are not clipped (test with :meth:`in_image`).
        """
        p = np.atleast_2d(np.asarray(points_cam_m, dtype=np.float64))
        if p.ndim != 2 or p.shape[1] != 3:
            raise InputError(f"points must be (N, 3) in the camera frame, got {p.shape}")
        z = p[:, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            zi = np.where(z > 0, 1.0 / z, np.nan)
        return np.column_stack([self.fx * p[:, 0] * zi + self.cx, self.fy * p[:, 1] * zi + self.cy])

    def unproject(self, uv_px: np.ndarray, depth_m: np.ndarray | float = 1.0) -> np.ndarray:
        """Points in the camera frame seen at pixels ``uv_px`` at the given depths.

        Args:
            uv_px: (N, 2) or (2,) pixel coordinates.
            depth_m: (N,) or scalar depth along the optical axis (camera z), metres.

        Returns:
            (N, 3) float64 points in the camera frame, metres (z equals ``depth_m``).
        """
        uv = np.atleast_2d(np.asarray(uv_px, dtype=np.float64))
        if uv.ndim != 2 or uv.shape[1] != 2:
            raise InputError(f"pixel coordinates must be (N, 2), got {uv.shape}")
        z = np.broadcast_to(np.asarray(depth_m, dtype=np.float64), (len(uv),))
        x = (uv[:, 0] - self.cx) / self.fx
        y = (uv[:, 1] - self.cy) / self.fy
        return np.column_stack([x * z, y * z, z])

    def in_image(self, uv_px: np.ndarray) -> np.ndarray:
        """(N,) bool: pixel coordinates (N, 2) fall inside [0, W) x [0, H) (NaN -> False)."""
        uv = np.atleast_2d(np.asarray(uv_px, dtype=np.float64))
        with np.errstate(invalid="ignore"):
            return (
                (uv[:, 0] >= 0)
                & (uv[:, 0] < self.width_px)
                & (uv[:, 1] >= 0)
                & (uv[:, 1] < self.height_px)
            )

    def pixel_centers(self) -> np.ndarray:
        """(H, W, 2) float64 ``(u, v)`` of every pixel centre (``(i + 0.5, j + 0.5)``)."""
        u = np.arange(self.width_px, dtype=np.float64) + 0.5
        v = np.arange(self.height_px, dtype=np.float64) + 0.5
        U, V = np.meshgrid(u, v)
        return np.stack([U, V], axis=-1)

    def ray_directions(self, uv_px: np.ndarray | None = None) -> np.ndarray:
        """Unit ray directions in the camera frame.

        Args:
            uv_px: (N, 2) pixel coordinates; ``None`` for every pixel centre.

        Returns:
            (N, 3) float64 unit vectors for given pixels, or (H, W, 3) for the whole image
            (row j, column i is the ray through pixel centre (i + 0.5, j + 0.5)).
        """
        if uv_px is None:
            uv = self.pixel_centers().reshape(-1, 2)
            shape: tuple[int, ...] = (self.height_px, self.width_px, 3)
        else:
            uv = np.atleast_2d(np.asarray(uv_px, dtype=np.float64))
            shape = (len(uv), 3)
        d = self.unproject(uv, 1.0)
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        return d.reshape(shape)

    def scaled(self, factor: float) -> PinholeCamera:
        """The same camera with the image resized by ``factor`` (> 0); FOV is kept."""
        if not factor > 0:
            raise InputError(f"scale factor must be > 0, got {factor}")
        w = max(1, round(self.width_px * factor))
        h = max(1, round(self.height_px * factor))
        sx, sy = w / self.width_px, h / self.height_px
        return PinholeCamera(w, h, self.fx * sx, self.fy * sy, self.cx * sx, self.cy * sy)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready intrinsics (``model: PINHOLE`` with COLMAP's parameter order)."""
        return {
            "model": "PINHOLE",
            "width_px": int(self.width_px),
            "height_px": int(self.height_px),
            "fx": float(self.fx),
            "fy": float(self.fy),
            "cx": float(self.cx),
            "cy": float(self.cy),
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> PinholeCamera:
        """Inverse of :meth:`to_dict`."""
        try:
            return cls(
                int(d["width_px"]),
                int(d["height_px"]),
                float(d["fx"]),
                float(d["fy"]),
                float(d["cx"]),
                float(d["cy"]),
            )
        except (KeyError, TypeError, ValueError) as e:
            raise InputError(
                f"camera intrinsics need width_px, height_px, fx, fy, cx, cy; got {d!r}"
            ) from e


@dataclass(frozen=True)
class OpenCVCamera:
    """A pinhole camera with OpenCV's radial-tangential lens distortion (COLMAP ``OPENCV``).

    A point ``(X, Y, Z)`` in the camera frame has normalized coordinates ``x = X / Z``,
    ``y = Y / Z``; with ``r2 = x^2 + y^2`` the lens moves it to

        x_d = x (1 + k1 r2 + k2 r2^2) + 2 p1 x y + p2 (r2 + 2 x^2)
        y_d = y (1 + k1 r2 + k2 r2^2) + p1 (r2 + 2 y^2) + 2 p2 x y

    and the pixel is ``(fx x_d + cx, fy y_d + cy)`` (pixel-centre convention of
    :class:`PinholeCamera`). Negative ``k1`` is barrel distortion: straight lines away from the
    centre bow outwards. The inverse (pixel -> ray) is solved per pixel by Newton's method,
    valid while the radial factor's derivative stays positive over the image (checked).

    Attributes:
        pinhole: image size, focal lengths and principal point, pixels.
        k1: first radial coefficient (per unit normalized radius squared).
        k2: second radial coefficient.
        p1: first tangential (decentering) coefficient.
        p2: second tangential coefficient.

    Example:
        >>> cam = OpenCVCamera(PinholeCamera.from_fov(84.0, 960, 540), k1=-0.1, k2=0.02)
        >>> uv = cam.project(np.array([[0.5, 0.3, 1.0]]))
        >>> bool(np.allclose(cam.ray_directions(uv)[0] * np.sqrt(1.34), [0.5, 0.3, 1.0]))
        True
    """

    pinhole: PinholeCamera
    k1: float = 0.0
    k2: float = 0.0
    p1: float = 0.0
    p2: float = 0.0

    def __post_init__(self) -> None:
        vals = (self.k1, self.k2, self.p1, self.p2)
        if not all(math.isfinite(v) for v in vals):
            raise InputError(f"distortion coefficients must be finite, got {vals}")

    @property
    def width_px(self) -> int:
        """Image width, pixels."""
        return self.pinhole.width_px

    @property
    def height_px(self) -> int:
        """Image height, pixels."""
        return self.pinhole.height_px

    @property
    def fx(self) -> float:
        """Focal length along x, pixels."""
        return self.pinhole.fx

    @property
    def fy(self) -> float:
        """Focal length along y, pixels."""
        return self.pinhole.fy

    @property
    def cx(self) -> float:
        """Principal point x, pixels."""
        return self.pinhole.cx

    @property
    def cy(self) -> float:
        """Principal point y, pixels."""
        return self.pinhole.cy

    def distort(self, xy: np.ndarray) -> np.ndarray:
        """(N, 2) distorted normalized coordinates of (N, 2) undistorted ones (see class)."""
        xy = np.atleast_2d(np.asarray(xy, dtype=np.float64))
        x, y = xy[:, 0], xy[:, 1]
        r2 = x * x + y * y
        radial = 1.0 + self.k1 * r2 + self.k2 * r2 * r2
        xd = x * radial + 2.0 * self.p1 * x * y + self.p2 * (r2 + 2.0 * x * x)
        yd = y * radial + self.p1 * (r2 + 2.0 * y * y) + 2.0 * self.p2 * x * y
        return np.column_stack([xd, yd])

    def undistort(self, xy_d: np.ndarray, iterations: int = 20) -> np.ndarray:
        """(N, 2) undistorted normalized coordinates of (N, 2) distorted ones (Newton).

        Raises:
            InputError: the model folds over (no unique inverse) at some of the points.
        """
        xd = np.atleast_2d(np.asarray(xy_d, dtype=np.float64))
        xy = xd.copy()
        k1, k2, p1, p2 = self.k1, self.k2, self.p1, self.p2
        for _ in range(iterations):
            x, y = xy[:, 0], xy[:, 1]
            r2 = x * x + y * y
            rad = 1.0 + k1 * r2 + k2 * r2 * r2
            drad = 2.0 * k1 + 4.0 * k2 * r2  # d radial / d (x or y), divided by the coordinate
            # Jacobian [[a, b], [b, d]] of distort() at (x, y) (symmetric for this model)
            a = rad + x * x * drad + 2.0 * p1 * y + 6.0 * p2 * x
            b = x * y * drad + 2.0 * p1 * x + 2.0 * p2 * y
            d = rad + y * y * drad + 6.0 * p1 * y + 2.0 * p2 * x
            det = a * d - b * b
            res = self.distort(xy) - xd
            if np.max(np.abs(res)) < 1e-13:
                break
            ok = det > 1e-12
            step = np.column_stack([d * res[:, 0] - b * res[:, 1], a * res[:, 1] - b * res[:, 0]])
            xy = xy - np.where(ok[:, None], step / np.where(ok, det, 1.0)[:, None], 0.5 * res)
        # a fold (non-positive Jacobian) or no convergence: no unique inverse there
        x, y = xy[:, 0], xy[:, 1]
        r2 = x * x + y * y
        rad, drad = 1.0 + k1 * r2 + k2 * r2 * r2, 2.0 * k1 + 4.0 * k2 * r2
        jac_det = (rad + x * x * drad) * (rad + y * y * drad) - (x * y * drad) ** 2
        if np.any(jac_det <= 0) or np.max(np.abs(self.distort(xy) - xd)) > 1e-9:
            raise InputError(
                "lens distortion folds over inside the image (k1, k2 too strong for this "
                f"field of view: k1={k1}, k2={k2}); use smaller coefficients"
            )
        return xy

    def project(self, points_cam_m: np.ndarray) -> np.ndarray:
        """(N, 2) distorted pixel coordinates of (N, 3) camera-frame points (NaN behind)."""
        p = np.atleast_2d(np.asarray(points_cam_m, dtype=np.float64))
        if p.ndim != 2 or p.shape[1] != 3:
            raise InputError(f"points must be (N, 3) in the camera frame, got {p.shape}")
        with np.errstate(divide="ignore", invalid="ignore"):
            zi = np.where(p[:, 2] > 0, 1.0 / p[:, 2], np.nan)
        xd = self.distort(p[:, :2] * zi[:, None])
        return np.column_stack([self.fx * xd[:, 0] + self.cx, self.fy * xd[:, 1] + self.cy])

    def ray_directions(self, uv_px: np.ndarray | None = None) -> np.ndarray:
        """Unit camera-frame rays through distorted pixels: (N, 3) for (N, 2) ``uv_px``, or
        (H, W, 3) for every pixel centre when ``uv_px`` is None (as :class:`PinholeCamera`)."""
        if uv_px is None:
            uv = self.pinhole.pixel_centers().reshape(-1, 2)
            shape: tuple[int, ...] = (self.height_px, self.width_px, 3)
        else:
            uv = np.atleast_2d(np.asarray(uv_px, dtype=np.float64))
            shape = (len(uv), 3)
        xd = np.column_stack([(uv[:, 0] - self.cx) / self.fx, (uv[:, 1] - self.cy) / self.fy])
        xy = self.undistort(xd)
        d = np.column_stack([xy, np.ones(len(xy))])
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        return d.reshape(shape)

    def in_image(self, uv_px: np.ndarray) -> np.ndarray:
        """(N,) bool: pixel coordinates fall inside the image (see :class:`PinholeCamera`)."""
        return self.pinhole.in_image(uv_px)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready intrinsics, ``model: OPENCV`` (COLMAP's fx, fy, cx, cy, k1, k2, p1, p2);
        :meth:`PinholeCamera.from_dict` reads its pinhole part."""
        d = self.pinhole.to_dict()
        d["model"] = "OPENCV"
        d.update(k1=float(self.k1), k2=float(self.k2), p1=float(self.p1), p2=float(self.p2))
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> OpenCVCamera:
        """Inverse of :meth:`to_dict`; a ``PINHOLE`` dict gives zero distortion."""
        try:
            coeffs = [float(d.get(k, 0.0)) for k in ("k1", "k2", "p1", "p2")]
        except (TypeError, ValueError, AttributeError) as e:
            raise InputError(f"camera distortion k1, k2, p1, p2 must be numbers, got {d!r}") from e
        return cls(PinholeCamera.from_dict(d), *coeffs)
