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

Diagnostic (not the bar): the surveyed GCP coordinates are averages of handheld GPS fixes
(``GPS_average.txt``), good to ~1-2 m. To separate the model's accuracy from theirs, the
benchmark also compares the triangulated targets with their positions in the reference
orthomosaic ``copr.png`` (OpenDroneMap, targets labelled 1-10; gcp_list's gcpNN is target
NN+1): a leave-one-out 2D similarity model -> mosaic, residuals in metres at the mosaic's
scale (its similarity to the surveyed coordinates). The mosaic positions below were found
as the dark-pixel centroid of each target around a position picked by eye, checked visually
(target 10 by eye: its label touches it); about +-1 px (3 cm).

A second diagnostic involves no virtr model at all: the 2D similarity from the mosaic's targets
to the surveyed coordinates over all 10 leaves 162 cm RMS (19-386 cm per target; 2026-12-25),
and no relabelling of the targets fits better, so the names are not mixed up. Against these
coordinates no reconstruction can reach the bar; the twin's ``bench_realistic_survey.py --gcp``
measures the same georegistration against RTK-grade coordinates.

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
MOSAIC_TARGETS_PX = {  # copr.png pixel (x right, y down) of targets 1..10
    1: (1748.3, 604.7), 2: (1694.2, 387.9), 3: (1419.7, 630.8), 4: (1280.8, 466.5),
    5: (1145.1, 655.6), 6: (969.3, 402.4), 7: (794.4, 617.9), 8: (668.4, 370.5),
    9: (472.3, 603.1), 10: (330.6, 426.7),
}  # fmt: skip


def mosaic_check(site: Path, gcp_file: Path) -> dict[str, float]:
    """Leave-one-out residuals, metres, of the model's targets against the orthomosaic."""
    import numpy as np
    import pycolmap

    from virtr.core.geo import geodetic_to_enu
    from virtr.io.gcp import read_gcp_list
    from virtr.reconstruct.gcp import GcpOptions, _place
    from virtr.reconstruct.gcp_fit import umeyama_2d

    rec = pycolmap.Reconstruction(str(site / "sfm"))
    gcps = read_gcp_list(gcp_file)
    llh = gcps.wgs84_llh()
    enu = geodetic_to_enu(llh, *llh.mean(axis=0))
    names, model, mosaic, survey = [], [], [], []
    for g, e in zip(gcps.points, enu, strict=True):
        X = _place(rec, g, GcpOptions(), 1.0, {})[0]
        if X is None or len(g.observations) < 2:
            continue
        names.append(g.name)
        model.append(X[:2])  # the model is levelled and in metres already
        x, y = MOSAIC_TARGETS_PX[int(g.name[3:]) + 1]
        mosaic.append((x, -y))
        survey.append(e[:2])
    model, mosaic, survey = (np.array(a) for a in (model, mosaic, survey))
    m_per_px = umeyama_2d(mosaic, survey)[0]
    out = {}
    for i, n in enumerate(names):
        k = np.arange(len(names)) != i
        s, R, t = umeyama_2d(model[k], mosaic[k])
        out[n] = float(np.linalg.norm(s * R @ model[i] + t - mosaic[i]) * m_per_px)
    return out


def survey_vs_mosaic(gcp_file: Path) -> tuple[dict[str, float], float]:
    """The surveyed coordinates against the orthomosaic alone (no virtr model): residuals,
    metres, of the 2D similarity mosaic -> survey over all targets, and the best RMS over every
    relabelling of the targets (Hungarian assignment after each two-point similarity), which
    would be far lower than the first if the file's names were mixed up."""
    import itertools

    import numpy as np
    from scipy.optimize import linear_sum_assignment

    from virtr.core.geo import geodetic_to_enu
    from virtr.io.gcp import read_gcp_list
    from virtr.reconstruct.gcp_fit import umeyama_2d

    gcps = read_gcp_list(gcp_file)
    llh = gcps.wgs84_llh()
    survey = geodetic_to_enu(llh, *llh.mean(axis=0))[:, :2]
    names = [g.name for g in gcps.points]
    mosaic = np.array([(x, -y) for x, y in (MOSAIC_TARGETS_PX[int(n[3:]) + 1] for n in names)])

    def fit_rms(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, float]:
        s, R, t = umeyama_2d(a, b)
        r = np.linalg.norm(s * a @ R.T + t - b, axis=1)
        return r, float(np.sqrt(np.mean(r**2)))

    res, _ = fit_rms(mosaic, survey)
    best = np.inf
    for i, j in itertools.combinations(range(len(names)), 2):
        for a, b in itertools.permutations(range(len(names)), 2):
            s, R, t = umeyama_2d(mosaic[[i, j]], survey[[a, b]])
            cost = np.linalg.norm((s * mosaic @ R.T + t)[:, None] - survey[None], axis=2)
            r, c = linear_sum_assignment(cost)
            best = min(best, fit_rms(mosaic[r], survey[c])[1])
    return dict(zip(names, res.tolist(), strict=True)), best


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--site", type=Path, default=None, help="site folder (default: temporary)")
    ap.add_argument("--reuse", action="store_true", help="re-georegister DIR/sfm only")
    ap.add_argument("--checkpoints", default="", help="comma-separated GCPs held out")
    ap.add_argument("--camera-model", default=None, help="SfmConfig.camera_model (OPENCV)")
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
        camera_model=args.camera_model or SfmConfig.camera_model,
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
    mos = mosaic_check(site, copr / "gcp_list.txt")
    rms = (sum(v * v for v in mos.values()) / len(mos)) ** 0.5
    print(
        f"diagnostic: model vs reference orthomosaic at {len(mos)} targets, leave-one-out "
        f"RMS {100 * rms:.1f} cm ("
        + ", ".join(f"{k} {100 * v:.0f}" for k, v in mos.items())
        + " cm): the surveyed coordinates, not the model, limit the checkpoint RMS"
    )
    res, best = survey_vs_mosaic(copr / "gcp_list.txt")
    rms = (sum(v * v for v in res.values()) / len(res)) ** 0.5
    print(
        f"diagnostic: surveyed coordinates vs the orthomosaic alone (no virtr model), 2D "
        f"similarity over all {len(res)} targets: RMS {100 * rms:.0f} cm ("
        + ", ".join(f"{k} {100 * v:.0f}" for k, v in res.items())
        + f" cm); best over every relabelling of the targets {100 * best:.0f} cm: the "
        "coordinates disagree with the photos by metres, not by a naming mix-up"
    )
    print(f"wall time: {wall:.0f} s ({'georegistration only' if args.reuse else 'SfM + GCPs'})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
