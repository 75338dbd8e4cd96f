"""Benchmark of the nerfstudio backend on the CPU: twin world -> survey -> SfM -> nerfacto.

Builds a coarse ``parking`` world, flies a small survey (nadir grid at 35 m + an oblique orbit,
~44 photos at 640 x 360), runs virtr's SfM, then :func:`run_nerfstudio_backend` with the
``CPU_SMOKE`` preset (small nerfacto, torch implementation) and prints the time of each step,
the points exported, and the accuracy against the ground-truth mesh (cloud-to-mesh distance).

Needs nerfstudio in its own environment (docs/nerfstudio.md). Run:
``python benchmarks/bench_nerfstudio_cpu.py --ns-bin /work/nsvenv/bin [--iterations 2000]``
"""

from __future__ import annotations

import argparse
import dataclasses
import tempfile
import time
from pathlib import Path

import numpy as np


def make_site(site: Path, width_px: int = 640, height_px: int = 360) -> dict[str, float]:
    """Write a small twin site with photos and a georegistered SITE/sfm; returns timings."""
    from virtr.reconstruct import SfmConfig, run_sfm
    from virtr.survey import SurveyConfig, run_survey
    from virtr.world import WorldConfig, build_world, save_world

    t = {}
    t0 = time.perf_counter()
    world = build_world(
        "parking", 0, WorldConfig(ground_spacing_m=1.0, heightfield_resolution_m=0.5)
    )
    save_world(world, site)
    t["world_s"] = time.perf_counter() - t0
    cfg = SurveyConfig(
        density=0.05, width_px=width_px, height_px=height_px, forward=False,
        nadir_altitude_m=35.0, nadir_margin_m=-40.0, nadir_sidelap=0.7,
        oblique_altitude_m=30.0, oblique_radius_m=25.0, oblique_pitch_deg=60.0,
    )  # fmt: skip
    t0 = time.perf_counter()
    run_survey(site, cfg, world=world)
    t["survey_s"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    sfm = run_sfm(site, SfmConfig(max_image_size_px=width_px))
    t["sfm_s"] = time.perf_counter() - t0
    t["sfm_registered"] = sfm.images_registered
    t["sfm_gps_rms_m"] = sfm.gps_rms_m
    return t


def cloud_to_truth_m(site: Path, points_m: np.ndarray) -> dict[str, float]:
    """Accuracy of the site-frame cloud against the site's ground-truth world (metres):
    median / p90 cloud-to-mesh distance, outlier share (> 0.3 m) and route completeness."""
    from virtr.reconstruct.accuracy import evaluate_recon
    from virtr.world import load_world

    acc = evaluate_recon(points_m, load_world(site))
    keys = ("accuracy_median_m", "accuracy_p90_m", "outlier_fraction", "completeness_route")
    return {k: float(acc[k]) for k in keys}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--ns-bin", default=None, help="folder of ns-train etc. (default: PATH)")
    ap.add_argument("--iterations", type=int, default=2000)
    ap.add_argument("--keep", type=Path, default=None, help="write the site here and keep it")
    ap.add_argument("--no-mesh", action="store_true")
    ap.add_argument("--reuse", action="store_true", help="keep the --keep site's survey and SfM")
    args = ap.parse_args()

    from virtr.reconstruct.nerfstudio_backend import CPU_SMOKE, run_nerfstudio_backend
    from virtr.reconstruct.products import load_recon

    cfg = dataclasses.replace(
        CPU_SMOKE, ns_bin_dir=args.ns_bin, max_num_iterations=args.iterations,
        mesh=not args.no_mesh,
    )  # fmt: skip
    with tempfile.TemporaryDirectory() as tmp:
        site = args.keep or Path(tmp) / "site"
        if args.reuse and (site / "sfm" / "report.json").is_file():
            print(f"site: reusing {site} (survey and SfM)")
        else:
            pre = make_site(site)
            print("site: " + ", ".join(f"{k} {v:.3g}" for k, v in pre.items()))
        res = run_nerfstudio_backend(site, cfg)
        print(f"nerfstudio on {res.device} ({res.implementation}), {args.iterations} iterations")
        print("seconds: " + ", ".join(f"{k} {v:.1f}" for k, v in res.timings_s.items()))
        it = res.timings_s["train"] / args.iterations
        print(f"train {it:.3f} s/iteration (setup included), {1 / it:.1f} it/s")
        print(f"points {res.num_points}, mesh vertices {res.num_mesh_vertices}")
        recon = load_recon(site).recon
        acc = cloud_to_truth_m(site, recon.points_m)
        print("cloud accuracy vs truth: " + ", ".join(f"{k} {v:.3f}" for k, v in acc.items()))
        if recon.mesh is not None:
            acc = cloud_to_truth_m(site, recon.mesh.vertices_m)
            print("mesh vertices vs truth: " + ", ".join(f"{k} {v:.3f}" for k, v in acc.items()))


if __name__ == "__main__":
    main()
