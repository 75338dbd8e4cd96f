"""Benchmark of the UAV survey: photos and milliseconds per photo for the ``parking`` site.

Builds the ``parking`` world (``virtr.world.presets.build_world``), flies the survey at a
density that gives >= 150 photos (default 0.03 -> 175 photos at 960 x 540) into a temporary
site and prints the photo count per pass, the time per photo (render and JPEG + EXIF write)
and the total. Use ``--keep DIR`` to keep the site for a look at the photos.

Run: ``python benchmarks/bench_survey.py [--density 0.03] [--width 960 --height 540]``
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--preset", default="parking")
    ap.add_argument("--density", type=float, default=0.03)
    ap.add_argument("--width", type=int, default=960)
    ap.add_argument("--height", type=int, default=540)
    ap.add_argument("--keep", type=Path, default=None, help="write the site here and keep it")
    args = ap.parse_args()

    from virtr.survey import SurveyConfig, run_survey
    from virtr.world.presets import build_world

    t0 = time.perf_counter()
    world = build_world(args.preset, 0)
    t_world = time.perf_counter() - t0
    cfg = SurveyConfig(density=args.density, width_px=args.width, height_px=args.height)
    with tempfile.TemporaryDirectory() as tmp:
        site = args.keep or Path(tmp) / "site"
        t0 = time.perf_counter()
        res = run_survey(site, cfg, world=world)
        t_all = time.perf_counter() - t0
        size_mb = sum(p.stat().st_size for p in res.images_dir.glob("*.jpg")) / 1e6
    f = res.figures
    print(f"world {args.preset}: {world.mesh.num_triangles} triangles, built in {t_world:.1f} s")
    print(f"cpu cores available: {os.cpu_count()}")
    print(f"density {args.density}: {f['num_photos']} photos {f['photos_per_pass']}")
    print(f"image {args.width} x {args.height}, {size_mb / f['num_photos']:.2f} MB per JPEG")
    print(
        f"ms per photo: {f['ms_per_photo']:.0f} (render {f['ms_per_photo_render']:.0f}, "
        f"write {f['ms_per_photo_write']:.0f}); survey total {t_all:.1f} s "
        f"(incl. scene build and plan)"
    )
    print(
        f"nadir forward overlap {f['plan']['nadir_forward_overlap']:.2f}, "
        f"lane spacing {f['plan']['nadir_lane_spacing_m']:.1f} m"
    )


if __name__ == "__main__":
    main()
