"""The exact map between a modelled reconstruction's frame and the true world (twin only).

The ``model`` backend distorts the truth with a global scale about a centre and a smooth,
low-frequency drift that depends on the horizontal position only::

    p_recon = c + s * (p_truth - c) + d(p_truth_xy)
    d(xy)   = sum_k A_k * sin(2 pi (u_k . xy) / lambda_k + phi_k)        (A_k in R^3)

:meth:`ReconMapping.truth_to_recon` evaluates it directly; :meth:`ReconMapping.recon_to_truth`
inverts it by Newton's method on xy (the drift's Jacobian is analytic), then solves z in closed
form; it converges to < 1e-9 m while the drift's horizontal Lipschitz bound
``sum_k 2 pi |A_k,xy| / lambda_k`` stays below ``s / 2`` (checked on construction).

It is saved as ``SITE/truth/recon_mapping.json`` so that a path taught in the reconstruction
can be mapped into the true world for evaluation; the estimator never reads it.

Example:
    >>> import numpy as np
    >>> m = ReconMapping(np.zeros(3), 1.01, np.array([[1.0, 0.0]]), np.array([40.0]),
    ...                  np.array([0.3]), np.array([[0.05, 0.0, 0.02]]))
    >>> p = np.array([[10.0, 5.0, 1.0]])
    >>> bool(np.abs(m.recon_to_truth(m.truth_to_recon(p)) - p).max() < 1e-9)
    True
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from virtr.core.errors import DataError, InputError
from virtr.io.atomic import write_json

MAPPING_FORMAT = "virtr.recon_mapping/1"
MAPPING_FILE = "recon_mapping.json"
"""Name of the mapping file under ``SITE/truth``."""


@dataclass(frozen=True)
class ReconMapping:
    """Scale about a centre plus a sum of sinusoidal drifts over xy (see the module docstring).

    Attributes:
        centre_m: (3,) map-frame point the scale is applied about, metres.
        scale: global scale s of the reconstruction (1 = none), > 0.
        directions_xy: (K, 2) unit wave directions u_k in the map's xy plane.
        wavelengths_m: (K,) wavelengths lambda_k, metres, > 0.
        phases_rad: (K,) phases phi_k, radians.
        amplitudes_m: (K, 3) drift amplitudes A_k along x, y, z, metres.
    """

    centre_m: np.ndarray
    scale: float
    directions_xy: np.ndarray
    wavelengths_m: np.ndarray
    phases_rad: np.ndarray
    amplitudes_m: np.ndarray

    def __post_init__(self) -> None:
        K = len(np.asarray(self.wavelengths_m).reshape(-1))
        shapes = {
            "centre_m": (np.shape(self.centre_m), (3,)),
            "directions_xy": (np.shape(self.directions_xy), (K, 2)),
            "phases_rad": (np.shape(self.phases_rad), (K,)),
            "amplitudes_m": (np.shape(self.amplitudes_m), (K, 3)),
        }
        for name, (got, want) in shapes.items():
            if got != want:
                raise InputError(f"ReconMapping.{name} must have shape {want}, got {got}")
        if not (np.isfinite(self.scale) and self.scale > 0):
            raise InputError(f"ReconMapping.scale must be finite and > 0, got {self.scale}")
        if K and not np.all(np.asarray(self.wavelengths_m) > 0):
            raise InputError("ReconMapping.wavelengths_m must all be > 0")
        if self.lipschitz_xy >= 0.5 * self.scale:
            raise InputError(
                f"the drift is too steep to invert (horizontal Lipschitz bound "
                f"{self.lipschitz_xy:.3f} >= scale / 2); lower its amplitude or raise its "
                "wavelength"
            )

    @classmethod
    def identity(cls, centre_m: np.ndarray | None = None) -> ReconMapping:
        """No scale error and no drift."""
        c = np.zeros(3) if centre_m is None else np.asarray(centre_m, dtype=np.float64)
        return cls(c, 1.0, np.zeros((0, 2)), np.zeros(0), np.zeros(0), np.zeros((0, 3)))

    @property
    def lipschitz_xy(self) -> float:
        """Upper bound on the horizontal drift's Jacobian norm (dimensionless)."""
        a = np.linalg.norm(np.asarray(self.amplitudes_m)[:, :2], axis=1)
        return float(np.sum(2.0 * np.pi * a / np.asarray(self.wavelengths_m)))

    def _arg(self, xy: np.ndarray) -> np.ndarray:
        k = 2.0 * np.pi / self.wavelengths_m
        return (xy @ self.directions_xy.T) * k + self.phases_rad  # (N, K)

    def drift(self, xy_m: np.ndarray) -> np.ndarray:
        """(N, 3) drift d(xy) in metres at (N, 2) truth map-frame xy."""
        return np.sin(self._arg(np.asarray(xy_m, dtype=np.float64))) @ self.amplitudes_m

    def drift_jacobian_xy(self, xy_m: np.ndarray) -> np.ndarray:
        """(N, 2, 2) derivative of the horizontal drift d_xy with respect to xy."""
        xy = np.asarray(xy_m, dtype=np.float64)
        g = np.cos(self._arg(xy)) * (2.0 * np.pi / self.wavelengths_m)  # (N, K)
        A, U = self.amplitudes_m[:, :2], self.directions_xy
        return np.einsum("nk,ki,kj->nij", g, A, U)

    def truth_to_recon(self, points_truth_m: np.ndarray) -> np.ndarray:
        """(N, 3) reconstruction-frame points of (N, 3) true map-frame points, metres."""
        p = _points(points_truth_m)
        c = np.asarray(self.centre_m, dtype=np.float64)
        return c + self.scale * (p - c) + self.drift(p[:, :2])

    def recon_to_truth(
        self, points_recon_m: np.ndarray, tol_m: float = 1e-10, max_iter: int = 30
    ) -> np.ndarray:
        """(N, 3) true map-frame points of (N, 3) reconstruction-frame points, metres.

        Newton's method on xy from the scale-only inverse, then z in closed form.

        Raises:
            InputError: no convergence to ``tol_m`` (cannot happen for a valid mapping).
        """
        q = _points(points_recon_m)
        c = np.asarray(self.centre_m, dtype=np.float64)
        s = self.scale
        t_xy = c[:2] + (q[:, :2] - c[:2]) / s
        for _ in range(max_iter):
            if len(self.wavelengths_m) == 0:
                break
            F = c[:2] + s * (t_xy - c[:2]) + self.drift(t_xy)[:, :2] - q[:, :2]
            if len(F) == 0 or np.abs(F).max() < tol_m:
                break
            J = self.drift_jacobian_xy(t_xy) + s * np.eye(2)
            t_xy = t_xy - np.linalg.solve(J, F[:, :, None])[:, :, 0]
        else:
            raise InputError("recon_to_truth did not converge; the mapping is not invertible")
        z = c[2] + (q[:, 2] - c[2] - self.drift(t_xy)[:, 2]) / s
        return np.column_stack([t_xy, z])

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready parameters (see :meth:`from_dict`)."""
        return {
            "format": MAPPING_FORMAT,
            "model": "p_recon = c + s * (p_truth - c) + sum_k A_k sin(2 pi u_k.xy / lambda_k "
            "+ phi_k); xy = p_truth[:2], map frame (site ENU), metres",
            "centre_m": np.asarray(self.centre_m, dtype=float).tolist(),
            "scale": float(self.scale),
            "directions_xy": np.asarray(self.directions_xy, dtype=float).tolist(),
            "wavelengths_m": np.asarray(self.wavelengths_m, dtype=float).tolist(),
            "phases_rad": np.asarray(self.phases_rad, dtype=float).tolist(),
            "amplitudes_m": np.asarray(self.amplitudes_m, dtype=float).tolist(),
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> ReconMapping:
        """Inverse of :meth:`to_dict`."""
        return cls(
            np.asarray(d["centre_m"], dtype=np.float64),
            float(d["scale"]),
            np.asarray(d["directions_xy"], dtype=np.float64).reshape(-1, 2),
            np.asarray(d["wavelengths_m"], dtype=np.float64).reshape(-1),
            np.asarray(d["phases_rad"], dtype=np.float64).reshape(-1),
            np.asarray(d["amplitudes_m"], dtype=np.float64).reshape(-1, 3),
        )


def _points(p: np.ndarray) -> np.ndarray:
    a = np.asarray(p, dtype=np.float64)
    if a.ndim != 2 or a.shape[1] != 3:
        raise InputError(f"points must be (N, 3), got {a.shape}")
    return a


def write_mapping(
    site_dir: str | os.PathLike[str], mapping: ReconMapping, extra: dict[str, Any] | None = None
) -> Path:
    """Write ``SITE/truth/recon_mapping.json`` atomically; ``extra`` adds provenance keys."""
    data = {**mapping.to_dict(), **(extra or {})}
    return write_json(Path(site_dir) / "truth" / MAPPING_FILE, data)


def load_mapping(site_dir: str | os.PathLike[str]) -> ReconMapping:
    """Read ``SITE/truth/recon_mapping.json``.

    Raises:
        DataError: missing or malformed (the message says how to recreate it).
    """
    path = Path(site_dir) / "truth" / MAPPING_FILE
    hint = "it is written by `virtr reconstruct --backend model`; re-run that backend"
    if not path.is_file():
        raise DataError(f"no reconstruction-to-truth mapping at {path}; {hint}")
    try:
        d = json.loads(path.read_text())
        if d.get("format") != MAPPING_FORMAT:
            raise ValueError(f"format is not {MAPPING_FORMAT}")
        return ReconMapping.from_dict(d)
    except (OSError, ValueError, KeyError, TypeError, InputError) as exc:
        raise DataError(f"cannot read {path} ({exc}); {hint}") from None
