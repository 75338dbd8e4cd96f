"""What the drone camera does to the light: blur, vignetting, auto-exposure, sensor noise.

:func:`develop` turns a rendered radiance image (8-bit display scale, float) into the 8-bit
photo the JPEG encoder gets, in this order (all in linear light, gamma 2.2):

1. optical blur: a Gaussian of ``optics_blur_px`` (lens + demosaicing);
2. motion blur: a line kernel along the image motion during the shutter time
   (:func:`motion_blur_px`: flight speed x exposure time, projected at the median depth);
3. vignetting: ``1 - (1 - corner) rho^2``, rho = distance from the principal point over the
   half diagonal;
4. auto-exposure: the gain pulls the photo's mean brightness towards 18 % grey by
   ``auto_exposure_strength`` and adds a random change of ``exposure_jitter_ev`` stops;
5. sensor noise: Gaussian with variance ``read^2 + shot_white^2 * signal / 255`` (DN);
6. gamma encoding and rounding to uint8.

Example:
    >>> import numpy as np
    >>> from virtr.survey.realism import CameraRealism
    >>> img = np.full((90, 160, 3), 128.0, np.float32)
    >>> a = develop(img, CameraRealism(seed=3), np.random.default_rng(0), (80.0, 45.0))
    >>> b = develop(img, CameraRealism(seed=3), np.random.default_rng(0), (80.0, 45.0))
    >>> a.dtype.name, bool((a == b).all()), bool(a[45, 80].mean() > a[0, 0].mean())
    ('uint8', True, True)
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from virtr.survey.realism import CameraRealism

GAMMA = 2.2
"""Display gamma of the rendered images and the JPEGs."""

MID_GREY = 0.18
"""Linear brightness auto-exposure meters towards."""


def motion_blur_px(
    velocity_map_mps: np.ndarray,
    R_map_cam: np.ndarray,
    fx_px: float,
    depth_m: float,
    exposure_time_s: float,
) -> np.ndarray:
    """(2,) image-plane blur (du, dv) in pixels: the camera's travel during the shutter, seen
    at ``depth_m`` along the optical axis (translation parallel to the image plane only)."""
    v_cam = np.asarray(R_map_cam, dtype=np.float64).T @ np.asarray(velocity_map_mps, float)
    if not (math.isfinite(depth_m) and depth_m > 0):
        return np.zeros(2)
    return fx_px * exposure_time_s * v_cam[:2] / depth_m


def line_kernel(blur_px: np.ndarray) -> np.ndarray | None:
    """Normalized 2-D kernel of a straight motion of (2,) pixels (bilinear splats); None when
    the motion is under 0.05 px."""
    b = np.asarray(blur_px, dtype=np.float64)
    length = float(np.hypot(*b))
    if length < 0.05:
        return None
    half = int(math.ceil(length / 2.0)) + 1
    k = np.zeros((2 * half + 1, 2 * half + 1))
    for s in np.linspace(-0.5, 0.5, max(2, int(math.ceil(length * 4)) + 1)):
        x, y = half + s * b[0], half + s * b[1]
        x0, y0 = int(math.floor(x)), int(math.floor(y))
        fx, fy = x - x0, y - y0
        k[y0, x0] += (1 - fx) * (1 - fy)
        k[y0, x0 + 1] += fx * (1 - fy)
        k[y0 + 1, x0] += (1 - fx) * fy
        k[y0 + 1, x0 + 1] += fx * fy
    return k / k.sum()


def vignetting(
    shape_hw: tuple[int, int], centre_px: tuple[float, float], corner: float
) -> np.ndarray:
    """(H, W) float32 relative illumination, 1 at ``centre_px`` (u, v), ``corner`` at rho = 1."""
    h, w = shape_hw
    u = np.arange(w, dtype=np.float32) + 0.5 - np.float32(centre_px[0])
    v = np.arange(h, dtype=np.float32) + 0.5 - np.float32(centre_px[1])
    rho2 = (u[None, :] ** 2 + v[:, None] ** 2) / np.float32((w * w + h * h) / 4.0)
    return (1.0 - np.float32(1.0 - corner) * rho2).astype(np.float32)


def develop(
    radiance: np.ndarray,
    realism: CameraRealism,
    rng: np.random.Generator,
    principal_px: tuple[float, float],
    blur_px: np.ndarray | None = None,
    info: dict[str, Any] | None = None,
) -> np.ndarray:
    """(H, W, 3) uint8 photo of an (H, W, 3) float radiance image on the 8-bit display scale.

    Args:
        radiance: rendered image, display-referred (0..255, gamma 2.2), float.
        realism: effect sizes (see the module's steps).
        rng: this photo's generator (exposure jitter, noise).
        principal_px: (u, v) centre of the vignetting, pixels.
        blur_px: (2,) motion blur in pixels, or None.
        info: filled with ``exposure_ev`` (the gain applied, stops) when given.
    """
    import cv2

    r = realism
    lin = np.power(np.clip(np.asarray(radiance, np.float32), 0, 255) / np.float32(255), GAMMA)
    if r.optics_blur_px > 0:
        lin = cv2.GaussianBlur(lin, (0, 0), r.optics_blur_px, borderType=cv2.BORDER_REFLECT)
    k = line_kernel(blur_px) if blur_px is not None else None
    if k is not None:
        lin = cv2.filter2D(lin, -1, k.astype(np.float32), borderType=cv2.BORDER_REFLECT)
    if r.vignetting_corner < 1.0:
        lin = lin * vignetting(lin.shape[:2], principal_px, r.vignetting_corner)[..., None]
    mean = max(float(lin.mean()), 1e-6)
    ev = r.auto_exposure_strength * math.log2(MID_GREY / mean)
    ev += r.exposure_jitter_ev * float(rng.standard_normal())
    dn = lin * np.float32(255.0 * 2.0**ev)
    if r.read_noise_dn > 0 or r.shot_noise_dn_at_white > 0:
        var = r.read_noise_dn**2 + (r.shot_noise_dn_at_white**2 / 255.0) * np.maximum(dn, 0)
        dn = dn + rng.standard_normal(dn.shape, dtype=np.float32) * np.sqrt(var)
    out = 255.0 * np.power(np.clip(dn, 0, 255) / np.float32(255), np.float32(1.0 / GAMMA))
    if info is not None:
        info["exposure_ev"] = ev
    return (out + np.float32(0.5)).astype(np.uint8)
