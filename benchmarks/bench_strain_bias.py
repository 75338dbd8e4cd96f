"""How far one strain about the robot misplaces it on a bent map: the model's floor, no noise.

The deformable localization registers a metric scan to a reconstruction's submap with the
model ``q_map = t + (I + E) R p`` (:mod:`virtr.localize.deformation`). A model reconstruction
(``virtr reconstruct --backend model``) is bent by a smooth drift of ~50 m wavelength, which is
not one strain over a 40 m scan. This script measures what that model mismatch alone costs,
with the twin's exact reconstruction mapping (``SITE/truth/recon_mapping.json``) and no map
noise, floaters or changes: at poses along the taught route it takes the true world's vertical
surfaces within the LiDAR's range (uniform samples of the world mesh, no occlusion), maps them
into the reconstruction with the known distortion, and fits translation and a 2-D linear map
(strain and rotation, a 3 % prior as the localization's) point-to-plane with each range weight
(``DeformationConfig.range_scale_m``), optionally with second-order (curvature) terms. It
prints the lateral error of the fitted robot position against where the distortion truly puts
it, rms and max over the route. Needs a site made with the model backend and a taught route.

With ``--exact-strain`` it also fits with the linear map held at the distortion's exact
Jacobian at the robot (only the translation, and with ``--curvature`` the second-order terms,
fitted): the floor of any estimator that knew the local strain perfectly. Where that floor is
as high as the estimated strain's, the error is not the strain estimate's but the distortion's
higher orders over the features the scan sees: a bend no low-order model about the robot
follows (a drift of ~50 m wavelength is most of a period across a 40 m scan's diameter).

    python benchmarks/bench_strain_bias.py --site SITE [--route default] [--every-m 2]
        [--scales none 20 16 12 8] [--curvature] [--exact-strain]
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np
import open3d as o3d
from scipy.spatial import cKDTree

from virtr.reconstruct.mapping import load_mapping
from virtr.teach.pathfile import read_teach_path

MAX_RANGE_M = 40.0
"""Scan range, metres (the estimator's crop)."""
STRAIN_PRIOR = 0.03
"""Standard deviation of each linear-map entry about zero, dimensionless."""
CURVATURE_PRIOR_PER_M = 0.003
"""Standard deviation of each second-order term, 1 / m."""
RESIDUAL_SIGMA_M = 0.10
"""Point-to-plane residual standard deviation that weighs the points against the priors."""


def vertical_surfaces(
    world_ply: Path, num_samples: int, seed: int
) -> tuple[np.ndarray, np.ndarray]:
    """(N, 3) points and (N, 2) unit horizontal normals of the world mesh's vertical surfaces
    (|n_z| < 0.7), sampled uniformly by area, world frame, metres."""
    mesh = o3d.io.read_triangle_mesh(str(world_ply))
    mesh.compute_vertex_normals()
    o3d.utility.random.seed(seed)
    cloud = mesh.sample_points_uniformly(num_samples)
    pts, nrm = np.asarray(cloud.points), np.asarray(cloud.normals)
    keep = np.abs(nrm[:, 2]) < 0.7
    n_xy = nrm[keep, :2]
    return pts[keep], n_xy / np.linalg.norm(n_xy, axis=1, keepdims=True)


def fit_lateral_bias(
    p_rel_m: np.ndarray,
    q_rel_m: np.ndarray,
    n_xy: np.ndarray,
    lateral_xy: np.ndarray,
    scale_m: float | None,
    curvature: bool,
    linear_known: np.ndarray | None = None,
) -> float:
    """Lateral error (m) of the fitted robot position, point-to-plane, weighted MAP.

    Args:
        p_rel_m: (N, 3) metric points relative to the true robot position.
        q_rel_m: (N, 3) the same points in the reconstruction, relative to where the
            distortion puts the robot.
        n_xy: (N, 2) unit horizontal normals.
        lateral_xy: (2,) unit lateral direction of the path in the reconstruction.
        scale_m: Gaussian range weight scale (None: uniform).
        curvature: also fit second-order terms (x^2 / 2, x y, y^2 / 2 per axis).
        linear_known: (2, 2) the linear map (deformation gradient minus identity) to hold
            fixed instead of fitting it (None: fit it under the 3 % prior).
    """
    x, y = p_rel_m[:, 0], p_rel_m[:, 1]
    n0, n1 = n_xy[:, 0], n_xy[:, 1]
    b = ((q_rel_m - p_rel_m)[:, :2] * n_xy).sum(axis=1)
    cols = [n0, n1]
    prior = [0.0, 0.0]
    if linear_known is None:
        cols += [n0 * x, n0 * y, n1 * x, n1 * y]
        prior += [1.0 / STRAIN_PRIOR**2] * 4
    else:
        b = b - ((p_rel_m[:, :2] @ np.asarray(linear_known).T) * n_xy).sum(axis=1)
    if curvature:
        cols += [n * f for n in (n0, n1) for f in (x * x / 2, x * y, y * y / 2)]
        prior += [1.0 / CURVATURE_PRIOR_PER_M**2] * 6
    A = np.column_stack(cols)
    r2 = x * x + y * y
    w = np.ones_like(r2) if scale_m is None else np.exp(-0.5 * r2 / scale_m**2)
    w = w / RESIDUAL_SIGMA_M**2
    H = (A * w[:, None]).T @ A + np.diag(prior)
    sol = np.linalg.solve(H, (A * w[:, None]).T @ b)
    return float(sol[:2] @ lateral_xy)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--site", required=True, type=Path, help="site made with --backend model")
    ap.add_argument("--route", default="default")
    ap.add_argument("--every-m", type=float, default=2.0, help="pose spacing along the route")
    ap.add_argument("--scales", nargs="+", default=["none", "20", "16", "12", "8"])
    ap.add_argument("--curvature", action="store_true", help="also fit second-order terms")
    ap.add_argument(
        "--exact-strain",
        action="store_true",
        help="also fit with the linear map held at the distortion's exact Jacobian",
    )
    ap.add_argument("--points", type=int, default=4000, help="points per pose")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()

    mapping = load_mapping(args.site)
    path = read_teach_path(args.site / "routes" / args.route / "teach_path.csv")
    xyz = path.T_map_base[:, :3, 3]
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(xyz[:, :2], axis=0), axis=1))])
    pick = np.searchsorted(s, np.arange(0.0, s[-1], args.every_m))
    robot_map = xyz[pick]
    tangent = np.gradient(robot_map[:, :2], axis=0)
    tangent /= np.linalg.norm(tangent, axis=1, keepdims=True)
    lateral = np.column_stack([-tangent[:, 1], tangent[:, 0]])
    robot_true = mapping.recon_to_truth(robot_map)
    pts, n_xy = vertical_surfaces(args.site / "truth" / "world.ply", 400_000, args.seed)
    tree = cKDTree(pts[:, :2])
    rng = np.random.default_rng(args.seed)
    cases = []  # per pose: relative metric points, relative map points, normals
    for c_true, c_map in zip(robot_true, robot_map, strict=True):
        idx = np.asarray(tree.query_ball_point(c_true[:2], MAX_RANGE_M), dtype=np.int64)
        idx = idx[np.linalg.norm(pts[idx, :2] - c_true[:2], axis=1) > 1.0]
        if len(idx) > args.points:
            idx = rng.choice(idx, args.points, replace=False)
        cases.append((pts[idx] - c_true, mapping.truth_to_recon(pts[idx]) - c_map, n_xy[idx]))
    # the exact linear map at each robot: scale plus the drift's Jacobian, minus identity
    exact = mapping.scale * np.eye(2) + mapping.drift_jacobian_xy(robot_true[:, :2]) - np.eye(2)
    print(f"{args.site} route {args.route}: {len(pick)} poses every {args.every_m} m")
    for linear in ("fitted", "exact") if args.exact_strain else ("fitted",):
        for curvature in (False, True) if args.curvature else (False,):
            for name in args.scales:
                scale = None if name == "none" else float(name)
                err = np.array(
                    [
                        fit_lateral_bias(
                            p, q, n, lat, scale, curvature, J if linear == "exact" else None
                        )
                        if len(p) >= 50
                        else math.nan
                        for (p, q, n), lat, J in zip(cases, lateral, exact, strict=True)
                    ]
                )
                ok = np.isfinite(err)
                model = ("strain" if linear == "fitted" else "exact strain") + (
                    " + curvature" if curvature else ""
                )
                rms_cm = 100 * np.sqrt(np.mean(err[ok] ** 2))
                worst = int(np.nanargmax(np.abs(err)))
                print(
                    f"  {model:24s} range weight {name:>5s}: lateral error rms {rms_cm:5.1f} cm, "
                    f"max {100 * abs(err[worst]):5.1f} cm at {s[pick[worst]]:5.1f} m "
                    f"({ok.sum()} poses with >= 50 points)"
                )


if __name__ == "__main__":
    main()
