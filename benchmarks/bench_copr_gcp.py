"""Benchmark of georegistration by ground control points on real photos: COPR (issue 12).

The 41 real COPR photos (Canon EOS XSi, no EXIF GPS) and OpenDroneMap's ``gcp_list.txt``
(10 GCPs, 27 marks, heights unknown) from ``../shared/data/aerial/copr``:

1. make a site as a user would: SITE/images holds the photos (copied), nothing else;
2. ``run_sfm`` with ``gcp_file`` (the default options of ``virtr reconstruct --backend sfm
   --gcp gcp_list.txt``): SIFT, exhaustive matching, incremental mapping, then each GCP
   triangulated from its marks and the model fitted onto them (levelled by its ground plane,
   2D similarity: the heights are unknown);
3. print registered images, the leave-one-out horizontal checkpoint RMS (each GCP held out
   in turn), per-GCP residuals and wall time.

Bar (issue 12): leave-one-out horizontal checkpoint RMS <= 15 cm.

Run: ``python benchmarks/bench_copr_gcp.py [--site DIR] [--reuse]`` (``--reuse``: keep the
SfM model already in DIR/sfm and only redo the GCP georegistration).
"""

from __future__ import annotations

import argparse
import shutil
import sys
import tempfile
import time
from pathlib import Path

BAR_LOO_RMS_M = 0.15


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--site", type=Path, default=None, help="site folder (default: temporary)")
    ap.add_argument("--reuse", action="store_true", help="re-georegister DIR/sfm only")
    ap.add_argument("--checkpoints", default="", help="comma-separated GCPs held out")
    args = ap.parse_args()
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
    from shared_data import SHARED_DATA

    from virtr.reconstruct import SfmConfig, run_sfm
    from virtr.reconstruct.gcp_site import regeoregister_sfm

    copr = SHARED_DATA / "aerial" / "copr"
    if not (copr / "gcp_list.txt").is_file():
        print(f"COPR data not found in {copr}")
        return 1
    site = args.site or Path(tempfile.mkdtemp(prefix="copr_"))
    if not (site / "images").is_dir():
        shutil.copytree(copr / "images", site / "images")
    cfg = SfmConfig(
        gcp_file=str(copr / "gcp_list.txt"),
        gcp_checkpoints=tuple(n for n in args.checkpoints.split(",") if n),
    )
    t0 = time.perf_counter()
    r = regeoregister_sfm(site, cfg) if args.reuse else run_sfm(site, cfg)
    wall = time.perf_counter() - t0
    print(r.summary())
    g = r.gcp
    print(f"site: {site}")
    print(f"registered images: {r.images_registered}/{r.images_total}")
    print(
        f"GCP leave-one-out horizontal RMS: {100 * g['loo_rms_m']:.1f} cm "
        f"(max {100 * g['loo_max_m']:.1f} cm; bar <= {100 * BAR_LOO_RMS_M:.0f} cm: "
        f"{'PASS' if g['loo_rms_m'] <= BAR_LOO_RMS_M else 'FAIL'})"
    )
    for p in g["points"]:
        loo = p["loo_horizontal_m"]
        fit = p["horizontal_m"]
        print(
            f"  {p['name']:8s} {p['role']:10s} {p['method'] or '-':12s} views {p['views']} "
            f"fit {'-' if fit is None else f'{100 * fit:5.1f} cm'} "
            f"LOO {'-' if loo is None else f'{100 * loo:5.1f} cm'}"
        )
    print(f"wall time: {wall:.0f} s ({'georegistration only' if args.reuse else 'SfM + GCPs'})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
