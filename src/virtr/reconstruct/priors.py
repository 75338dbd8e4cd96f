"""Position priors for bundle adjustment: EXIF GPS of the photos as weighted pose priors.

COLMAP's incremental mapper takes a position prior per image (``pycolmap.PosePrior``) and, with
``use_prior_position``, adds a covariance-weighted position residual to every global bundle
adjustment (with a Cauchy loss, so a bad fix cannot drag the block), instead of only fitting
a Sim(3) afterwards. The priors are written in the site frame (local ENU at the site's geo
origin, metres), so the mapper's model comes out metric and z-up already; the Sim(3) of
:mod:`virtr.reconstruct.sfm` then only checks and reports the GPS residuals.

Sigma per photo: the EXIF ``GPSHPositioningError`` (metres, horizontal) when present, else
``SfmConfig.gps_prior_sigma_m``; vertical sigma = horizontal * ``gps_prior_vertical_factor``
(GPS heights are 1.5-3x worse than positions; barometric offsets worse still).

Example:
    >>> cov = prior_covariance(2.0, 2.0)
    >>> cov.diagonal().tolist()
    [4.0, 4.0, 16.0]
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from virtr.core.errors import DataError
from virtr.io.exif import read_gps_accuracy


def prior_covariance(sigma_h_m: float, vertical_factor: float) -> np.ndarray:
    """(3, 3) ENU position covariance, m^2, of a horizontal sigma and a vertical factor."""
    s = float(sigma_h_m)
    return np.diag([s * s, s * s, (s * vertical_factor) ** 2])


def write_position_priors(
    db: Path, images: Path, enu: dict[str, np.ndarray], config
) -> dict[str, float]:
    """Replace the database's pose priors by site-frame GPS position priors.

    Args:
        db: the COLMAP database (after feature extraction, which writes WGS84 priors without
            covariance and an upright-camera gravity that is wrong for nadir photos).
        images: the photo folder (for GPSHPositioningError).
        enu: (3,) site-frame ENU metres per photo name with a full GPS fix.
        config: the SfmConfig (``gps_prior_sigma_m``, ``gps_prior_vertical_factor``).

    Returns:
        The horizontal sigma, metres, used per photo name.
    """
    import pycolmap

    sigmas: dict[str, float] = {}
    database = pycolmap.Database.open(db)
    try:
        database.clear_pose_priors()
        for im in database.read_all_images():
            if im.name not in enu:
                continue
            try:
                acc = read_gps_accuracy(images / im.name)
            except DataError:
                acc = None
            sigma = acc if acc is not None and acc > 0 else config.gps_prior_sigma_m
            prior = pycolmap.PosePrior(
                position=np.asarray(enu[im.name], dtype=np.float64),
                position_covariance=prior_covariance(sigma, config.gps_prior_vertical_factor),
                coordinate_system=pycolmap.PosePriorCoordinateSystem.CARTESIAN,
                corr_data_id=pycolmap.data_t(
                    pycolmap.sensor_t(pycolmap.SensorType.CAMERA, im.camera_id), im.image_id
                ),
            )
            database.write_pose_prior(prior)
            sigmas[im.name] = float(sigma)
    finally:
        database.close()
    return sigmas
