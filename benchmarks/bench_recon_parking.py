"""Benchmark of photogrammetry on the twin: ``parking`` world -> survey -> SfM -> MVS -> accuracy.

Stages (each timed; with ``--site DIR --reuse`` a stage whose output already exists is skipped,
so a long run can be resumed or the MVS stage re-tuned alone):

1. build the ``parking`` world (seed 0) and save it as the site's truth;
2. fly the survey (default density 0.05: ~290 photos at 960 x 540, 51 % nadir forward overlap)
   with the *ideal* camera (``realism=IDEAL``; see ``bench_realistic_survey.py`` for the
   realistic drone camera);
3. ``run_sfm`` (SIFT at native size, <= 2048 features, spatial GPS matching with 15
   neighbours, incremental mapper with a bounded bundle-adjustment budget, intrinsics held at
   the survey camera's exact EXIF values) -> georegistered SITE/sfm;
4. ``run_mvs`` (SGBM on rectified neighbour pairs, multi-view filter, fusion, mesh) -> SITE/recon;
5. accuracy of the fused cloud against the true mesh: median / p90 cloud-to-truth distance
   and completeness of the ground within 3 m of the default route
   (``virtr.reconstruct.accuracy.evaluate_recon`` when it exists, else a local fallback).

Bar (issue 3): median <= 5 cm, p90 <= 15 cm, ground completeness along the route >= 95 %,
everything within 20 minutes on a 2-core machine.

Run: ``python benchmarks/bench_recon_parking.py [--density 0.05] [--site DIR] [--reuse]``
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from pathlib import Path

import numpy as np

BAR = {"median_m": 0.05, "p90_m": 0.15, "completeness": 0.95, "total_s": 1200.0}


def fallback_accuracy(points_m: np.ndarray, world, route_xy_m: np.ndarray) -> dict:
    """Median / p90 distance of the cloud to the true mesh and ground completeness near the route.

    Completeness: share of 0.25 m grid cells of the true ground within 3 m of the route that
    hold a reconstructed point within 0.25 m (xy) whose height is within 0.15 m of the truth.
    """
    import open3d as o3d
    from scipy.spatial import cKDTree

    m = world.mesh
    off = m.vertices_m.mean(axis=0)
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(
        o3d.core.Tensor((m.vertices_m - off).astype(np.float32)),
        o3d.core.Tensor(np.asarray(m.triangles, np.uint32)),
    )
    q = o3d.core.Tensor((points_m - off).astype(np.float32))
    d = scene.compute_distance(q).numpy()
    # ground cells along the route
    route = np.asarray(route_xy_m, float)
    seg = np.linspace(0, 1, 8)[:, None, None]
    dense = (route[:-1][None] * (1 - seg) + route[1:][None] * seg).reshape(-1, 2)
    lo, hi = dense.min(axis=0) - 3.0, dense.max(axis=0) + 3.0
    gx, gy = np.meshgrid(np.arange(lo[0], hi[0], 0.25), np.arange(lo[1], hi[1], 0.25))
    cells = np.c_[gx.ravel(), gy.ravel()]
    near, _ = cKDTree(dense).query(cells, distance_upper_bound=3.0)
    cells = cells[np.isfinite(near)]
    zt = world.heightfield.sample(cells, "ground")
    tree = cKDTree(points_m[:, :2])
    hits = tree.query_ball_point(cells, 0.25)
    ok = np.array(
        [
            bool(h) and np.min(np.abs(points_m[h, 2] - z)) < 0.15
            for h, z in zip(hits, zt, strict=True)
        ]
    )
    return {
        "median_m": float(np.median(d)),
        "p90_m": float(np.percentile(d, 90)),
        "mean_m": float(np.mean(d)),
        "completeness": float(ok.mean()),
        "ground_cells": len(cells),
        "source": "benchmark fallback (Open3D compute_distance)",
    }


def accuracy(points_m: np.ndarray, world) -> dict:
    try:
        from virtr.reconstruct.accuracy import evaluate_recon
    except ImportError:
        return fallback_accuracy(points_m, world, world.default_route_xy_m)
    out = dict(evaluate_recon(points_m, world, world.default_route_xy_m))
    out["source"] = "virtr.reconstruct.accuracy.evaluate_recon"
    # the bar's names (evaluate_recon's own keys are kept too)
    out["median_m"] = out.get("accuracy_median_m", float("nan"))
    out["p90_m"] = out.get("accuracy_p90_m", float("nan"))
    out["completeness"] = out.get("completeness_route", float("nan"))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--density", type=float, default=0.05)
    ap.add_argument("--no-oblique", action="store_true", help="fly nadir + forward passes only")
    ap.add_argument("--site", type=Path, default=None, help="site folder to write (and keep)")
    ap.add_argument("--reuse", action="store_true", help="skip stages whose outputs exist")
    ap.add_argument("--stop-after", choices=("survey", "sfm", "mvs"), default=None)
    ap.add_argument("--max-features", type=int, default=2048, help="SIFT features per photo")
    ap.add_argument("--neighbors", type=int, default=15, help="spatial matcher neighbours")
    ap.add_argument("--mapper", choices=("incremental", "global"), default="incremental")
    ap.add_argument("--mvs-scale", type=float, default=None, help="MvsConfig.image_scale")
    ap.add_argument(
        "--oracle-poses", action="store_true",
        help="diagnostic: also run MVS on a COLMAP model of the TRUE survey poses (no SfM), to "
        "separate MVS accuracy from SfM pose errors",
    )  # fmt: skip
    args = ap.parse_args()

    from virtr.reconstruct import SfmConfig, run_sfm
    from virtr.survey import SurveyConfig, run_survey
    from virtr.world.presets import build_world
    from virtr.world.store import save_world

    tmpdir = tempfile.TemporaryDirectory()
    site = args.site or Path(tmpdir.name) / "site"
    site.mkdir(parents=True, exist_ok=True)
    times: dict[str, float] = {}
    print(f"site {site}; cpu cores {os.cpu_count()}")

    t0 = time.perf_counter()
    world = build_world("parking", 0)
    if not (args.reuse and (site / "truth" / "world.json").is_file()):
        save_world(world, site)
    times["world"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    if not (args.reuse and (site / "images" / "survey_summary.json").is_file()):
        # the ideal camera (exact pinhole, exact GPS): this benchmark measures the pipeline on
        # exact photos; bench_realistic_survey.py flies the realistic drone camera
        from virtr.survey.realism import IDEAL

        scfg = SurveyConfig(density=args.density, oblique=not args.no_oblique, realism=IDEAL)
        res = run_survey(site, scfg, world=world)
        f = res.figures
        print(f"survey: {f['num_photos']} photos {f['photos_per_pass']}, "
              f"nadir forward overlap {f['plan']['nadir_forward_overlap']:.2f}")  # fmt: skip
    times["survey"] = time.perf_counter() - t0
    if args.stop_after == "survey":
        return

    t0 = time.perf_counter()
    if not (args.reuse and (site / "sfm" / "report.json").is_file()):
        # intrinsics stay at the survey's exact EXIF pinhole (auto: survey_summary.json);
        # the bundle-adjustment budget is SfmConfig's bounded default
        cfg = SfmConfig(
            max_image_size_px=960, max_num_features=args.max_features, matcher="spatial",
            spatial_max_neighbors=args.neighbors, spatial_max_distance_m=40.0,
            mapper=args.mapper,
        )  # fmt: skip
        r = run_sfm(site, cfg)
        print("sfm:", r.summary().replace("\n", "\n  "))
    else:
        rep = json.loads((site / "sfm" / "report.json").read_text())
        print(f"sfm (reused): {rep['images_registered']}/{rep['images_total']} registered, "
              f"{rep['num_points3D']} points, GPS RMS {rep['gps_rms_m']} m")  # fmt: skip
    times["sfm"] = time.perf_counter() - t0
    sfm_pose_error(site)
    if args.stop_after == "sfm":
        print("stage seconds:", {k: round(v, 1) for k, v in times.items()})
        return

    from virtr.reconstruct.mvs import MvsConfig, run_mvs

    mcfg = MvsConfig() if args.mvs_scale is None else MvsConfig(image_scale=args.mvs_scale)
    if args.oracle_poses:
        oracle(site, world, mcfg)
    t0 = time.perf_counter()
    m = run_mvs(site, mcfg)
    times["mvs"] = time.perf_counter() - t0
    print("mvs:", m.summary().replace("\n", "\n  "))

    t0 = time.perf_counter()
    acc = accuracy(m.recon.points_m, world)
    times["accuracy"] = time.perf_counter() - t0
    total = sum(v for k, v in times.items() if k != "accuracy")
    print("accuracy:", json.dumps(acc, indent=None, default=float))
    print("stage seconds:", {k: round(v, 1) for k, v in times.items()},
          f"pipeline total {total:.0f} s")  # fmt: skip
    verdict = {
        "median_m": acc["median_m"] <= BAR["median_m"],
        "p90_m": acc["p90_m"] <= BAR["p90_m"],
        "completeness": acc.get("completeness", 0.0) >= BAR["completeness"],
        "total_s": total <= BAR["total_s"],
    }
    print("bar:", BAR, "pass:", verdict)


def oracle(site: Path, world, mcfg) -> None:
    """MVS from the true survey poses (a diagnostic, not the pipeline): SITE/oracle_site."""
    from virtr.reconstruct.mvs import run_mvs
    from virtr.reconstruct.posed_model import write_posed_model
    from virtr.survey import SurveyRenderer, read_cameras

    t0 = time.perf_counter()
    osite = site / "oracle_site"
    osite.mkdir(exist_ok=True)
    if not (osite / "images").exists():
        (osite / "images").symlink_to(site / "images")
    names, T, cam = read_cameras(site / "truth" / "survey_cameras.json")
    r = SurveyRenderer(world.mesh, num_threads=0)
    dz = cam.ray_directions()[..., 2]
    depth = np.stack([np.where(np.isfinite(t), t * dz, 0.0)
                      for t in (r.render(cam, Ti, return_depth=True)[1] for Ti in T)])  # fmt: skip
    n = write_posed_model(osite / "sfm", names, T, cam, depth, stride_px=32)
    t_model = time.perf_counter() - t0
    t0 = time.perf_counter()
    m = run_mvs(osite, mcfg)
    t_mvs = time.perf_counter() - t0
    print(f"ORACLE (true poses, {len(names)} views, {n} sparse points from true depth, model "
          f"{t_model:.0f} s): mvs {t_mvs:.0f} s")  # fmt: skip
    print("  " + m.summary().replace("\n", "\n  "))
    print("  oracle accuracy:", json.dumps(accuracy(m.recon.points_m, world), default=float))


def sfm_pose_error(site: Path) -> None:
    """Print the SfM camera-centre and viewing-direction errors against the true survey poses."""
    import pycolmap

    from virtr.survey import read_cameras

    names, T, _ = read_cameras(site / "truth" / "survey_cameras.json")
    truth = dict(zip(names, T, strict=True))
    rec = pycolmap.Reconstruction(str(site / "sfm"))
    dc, da = [], []
    for im in rec.images.values():
        if not im.has_pose or im.name not in truth:
            continue
        Tt = truth[im.name]
        dc.append(np.linalg.norm(np.asarray(im.projection_center()) - Tt[:3, 3]))
        R = im.cam_from_world().rotation.matrix()
        cosang = np.clip((np.trace(R @ Tt[:3, :3]) - 1) / 2, -1, 1)
        da.append(np.degrees(np.arccos(cosang)))
    dc, da = np.array(dc), np.array(da)
    print(
        f"sfm poses vs truth ({len(dc)} images): centre median {np.median(dc):.3f} m, "
        f"max {dc.max():.3f} m; rotation median {np.median(da):.3f} deg, max {da.max():.3f}"
    )


if __name__ == "__main__":
    main()
