"""Benchmark of the ``model`` reconstruction backend on the ``parking`` site.

Builds the ``parking`` world into a temporary site, runs the model backend with its defaults
(5 cm normal noise, 5 cm drift over ~50 m, no scale error, no holes or floaters) first with no
survey (visibility from the default survey plan), then after flying a survey
(``SurveyConfig(density=0.05)``, which renders the photos: minutes) with visibility from its
cameras, and prints for each: points, seconds (and per step), accuracy median / p90 against
the truth, route and visible completeness. ``--errors`` adds a run with holes, floaters and a
scale error.

Run: ``python benchmarks/bench_recon_model.py [--no-survey] [--errors] [--keep DIR]``
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path


def report(label: str, fig: dict, seconds: float) -> None:
    """Print one run's figures."""
    a = fig["accuracy"]
    print(f"--- {label}")
    print(f"viewpoints: {fig['viewpoints']}")
    print(
        f"points {fig['num_points']:,} of {fig['num_samples']:,} samples "
        f"(spacing {fig['point_spacing_m']:.2f} m, visible {fig['visible_fraction']:.1%}), "
        f"mesh {fig['mesh_triangles']:,} triangles; {seconds:.1f} s"
    )
    print("steps: " + ", ".join(f"{k} {v:.1f}" for k, v in fig["seconds"].items()))
    print(
        f"accuracy vs truth: median {100 * a['accuracy_median_m']:.2f} cm, "
        f"p90 {100 * a['accuracy_p90_m']:.2f} cm, mean {100 * a['accuracy_mean_m']:.2f} cm, "
        f"max {100 * a['accuracy_max_m']:.1f} cm (on {a['num_points_evaluated']:,} points), "
        f"outliers {a['outlier_fraction']:.2%}"
    )
    print(
        f"completeness (< {a['completeness_threshold_m']} m): route ground "
        f"{a['completeness_route']:.1%}, visible surfaces {a['completeness_visible']:.1%}; "
        f"density {a['density_per_m2_xy']:.0f} pts/m^2 over {a['covered_area_xy_m2']:.0f} m^2; "
        f"drift rms {100 * fig['drift_rms_m']:.1f} cm, scale {fig['scale']:.4f}"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--preset", default="parking")
    ap.add_argument("--density", type=float, default=0.05, help="survey photo density")
    ap.add_argument("--no-survey", action="store_true", help="skip the survey run")
    ap.add_argument("--errors", action="store_true", help="add a holes/floaters/scale run")
    ap.add_argument("--keep", type=Path, default=None, help="write the site here and keep it")
    args = ap.parse_args()

    from virtr.reconstruct.model_backend import ModelBackendConfig, run_model_backend
    from virtr.survey import SurveyConfig, run_survey
    from virtr.world import build_world, save_world

    print(f"cpu cores available: {os.cpu_count()}")
    with tempfile.TemporaryDirectory() as tmp:
        site = args.keep or Path(tmp) / "site"
        t0 = time.perf_counter()
        world = build_world(args.preset, 0)
        save_world(world, site)
        print(
            f"world {args.preset}: {world.mesh.num_triangles:,} triangles, "
            f"built and saved in {time.perf_counter() - t0:.1f} s"
        )

        t0 = time.perf_counter()
        res = run_model_backend(site)
        report("model backend, no survey", res.figures, time.perf_counter() - t0)
        if args.errors:
            cfg = ModelBackendConfig(hole_fraction=0.1, floater_fraction=0.01, scale_error=0.005)
            t0 = time.perf_counter()
            res = run_model_backend(site, cfg, seed=1)
            report("holes 10 %, floaters 1 %, scale +0.5 %", res.figures, time.perf_counter() - t0)
        if not args.no_survey:
            t0 = time.perf_counter()
            sv = run_survey(site, SurveyConfig(density=args.density), world=world)
            print(
                f"--- survey density {args.density}: {sv.num_photos} photos "
                f"in {time.perf_counter() - t0:.0f} s"
            )
            t0 = time.perf_counter()
            res = run_model_backend(site)
            report("model backend, with the survey", res.figures, time.perf_counter() - t0)


if __name__ == "__main__":
    main()
