"""Benchmark of SfM (+ MVS) on the twin's *realistic* survey: does the map keep its scale?

Stages (timed; ``--site DIR --reuse`` skips a stage whose output exists):

1. build the ``parking`` world (seed 0) as the site's truth;
2. fly the survey at density 0.05 with ``--realism`` (default ``drone``: true focal length
   +2 % off the EXIF value, principal point offset, barrel distortion k1 -0.11 / k2 0.03,
   vignetting, noise, motion blur, auto-exposure, JPEG, 1-3 m GPS error with a slow bias,
   barometric altitude 12 m off, DJI XMP tags; see ``virtr.survey.realism``);
3. ``run_sfm`` with the parking benchmark's settings; intrinsics are refined (``auto``: the
   photos are not an ideal survey), as on real photos;
4. optionally ``run_mvs`` (``--mvs``) and the cloud-to-truth accuracy.

Printed figures, against ``SITE/truth/survey_cameras.json`` (the truth the estimator never
sees):

- registered photos / all;
- focal length found vs the true focal length (%), and vs the nominal EXIF value;
- the horizontal and vertical scale of the georegistered map as delivered: least-squares
  ratio of the centred SfM camera centres to the centred true ones (site frame, no fit);
- a Sim(3) fit of the SfM camera centres onto the true centres (Umeyama, ``virtr.core.sim3``):
  its scale, the RMS residual, and after the fit the horizontal and vertical scale of the
  camera network (its shape: anisotropy the fit cannot remove);
- the ground depth under the nadir cameras: median height of each nadir camera above the
  sparse points under it (within 2 m in xy), SfM / truth, in the delivered map and after the
  Sim(3) fit; this is the figure the nadir focal-length failure moves (ground 15 % too deep
  in the issue);
- with ``--mvs``: cloud-to-truth median / p90 and ground completeness along the route;
- wall time of each stage (the machine was shared when it was measured: say so).

Bar (issue 12, after camera priors): focal within 0.5 % of the truth, horizontal / vertical
scale within 0.3 %, cloud median <= 3 cm, p90 <= 10 cm, <= 15 min.

Before and after the lens model (2026-12-25, this 2-core machine, idle; seed 0):
``--camera-model SIMPLE_RADIAL --hold-principal-point`` (the defaults until then): vertical scale
-1.32 %, a 21 cm bowl at 50 m, cloud 13.7 / 34.0 cm; ``--hold-principal-point`` (OPENCV):
-0.07 %, 7 cm, 6.5 / 18.2 cm, focal +0.54 %; the defaults (OPENCV, principal point freed with
the focal length): focal -0.11 %, vertical scale -0.20 %, 1 cm, 3.2 / 8.2 cm, 6.6 min in all.

Another lens: ``--focal-error -0.015 --k1 -0.05 --k2 0.012 --p1 2e-4 --p2=-1e-4
--principal-offset 0.008 -0.006 --seed 2`` (2026-12-25: focal +0.03 %, k1 -0.0500, k2 0.0121,
principal point within 0.2 px, scales within 0.07 %, cloud 1.1 / 6.1 cm after the cameras'
Sim(3), 26.1 / 34.5 cm as delivered: the barometric height left that map 25 cm low).

With ``--gcp 8`` (8 ground control targets in the photos, an RTK rover's 2 / 3 cm, the model
georegistered by them instead of the GPS; 2026-12-25, new surveys of seeds 0, 1 and 2 with the
lens above): leave-one-out checkpoints 5.2 / 3.2 / 3.6 cm horizontal, 2.8 / 5.3 / 2.3 cm
vertical; cloud as delivered 2.3 / 5.8, 2.3 / 6.6 and 2.7 / 7.1 cm; 6.3-7.7 min in all (the
GCP similarity alone: measured before the GCP bundle adjustment, which on seed 1 gave
2.5 / 6.0 cm). ``--nadir-only --gcp 8``: 72.6 / 129.5 cm with the similarity alone (the bowed
block), 1.2 / 4.3 cm with the GCP bundle adjustment and snapped marks (dome at 50 m +0.85 ->
+0.01 m); the full surveys at 1fab167 (both): 1.6 / 5.1, 2.5 / 5.9 and 2.9 / 7.1 cm.

Run: ``python benchmarks/bench_realistic_survey.py [--realism drone] [--mvs] [--site DIR]
[--camera-model M] [--hold-principal-point] [--focal-error F --k1 K1 ...] [--gcp N]``
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
BAR = {"focal_pct": 0.5, "scale_pct": 0.3, "median_m": 0.03, "p90_m": 0.10, "total_s": 900.0}
GCP_LOO_BAR_M = 0.15
"""Leave-one-out horizontal checkpoint RMS bar of issue 12 (set for COPR's GCPs), metres."""


def focal_of(rec) -> list[tuple[str, float, list[float]]]:
    """(model name, mean focal length px, all params) of every camera of a pycolmap model."""
    out = []
    for cam in rec.cameras.values():
        idx = list(cam.focal_length_idxs())
        p = np.asarray(cam.params, float)
        out.append((cam.model.name, float(np.mean(p[idx])), [round(float(x), 5) for x in p]))
    return out


def scale_figures(site: Path) -> dict:
    """Registered photos, Sim(3) scale and per-axis scales of SfM vs the true cameras."""
    import pycolmap

    from virtr.core.sim3 import apply_similarity, decompose_similarity, umeyama_sim3

    truth = json.loads((site / "truth" / "survey_cameras.json").read_text())
    rows = {r["name"]: r for r in truth["images"]}
    rec = pycolmap.Reconstruction(str(site / "sfm"))
    names = sorted(im.name for im in rec.images.values() if im.has_pose and im.name in rows)
    by_name = {im.name: im for im in rec.images.values()}
    est = np.array([np.asarray(by_name[n].projection_center()) for n in names])
    tru = np.array([np.asarray(rows[n]["T_map_cam"])[:3, 3] for n in names])
    S = umeyama_sim3(est, tru)
    s, _, _ = decompose_similarity(S)
    al = apply_similarity(S, est)
    res = np.linalg.norm(al - tru, axis=1)
    ct = tru - tru.mean(axis=0)

    def axis_scales(pts: np.ndarray) -> tuple[float, float]:
        """Horizontal and vertical scale; the vertical is NaN for a nearly level flight
        (height spread < 2 m: the nadir-only survey), where the ground depth measures it."""
        c = pts - pts.mean(axis=0)
        h = float(np.sum(c[:, :2] * ct[:, :2]) / np.sum(ct[:, :2] ** 2))
        if np.std(ct[:, 2]) < 2.0:
            return h, float("nan")
        return h, float(np.sum(c[:, 2] * ct[:, 2]) / np.sum(ct[:, 2] ** 2))

    h_scale, v_scale = axis_scales(al)  # the shape, after the Sim(3) fit
    h_geo, v_geo = axis_scales(est)  # the georegistered map as delivered (site frame)
    # ground depth under the nadir cameras, from the sparse points: in the delivered map and
    # after the Sim(3) fit (the fit's scale removed)
    from scipy.spatial import cKDTree

    raw = np.array([p.xyz for p in rec.points3D.values()]).reshape(-1, 3)

    def ground_depth(centres: np.ndarray, pts: np.ndarray) -> tuple[float, int]:
        if len(pts) == 0:
            return float("nan"), 0
        tree = cKDTree(pts[:, :2])
        ratios = []
        for n, c in zip(names, centres, strict=True):
            near = tree.query_ball_point(c[:2], 2.0) if rows[n]["pass"] == "nadir" else []
            if len(near) >= 5:
                ratios.append((c[2] - np.median(pts[near, 2])) / rows[n]["height_agl_m"])
        return (float(np.median(ratios)) if ratios else float("nan")), len(ratios)

    depth_fit, n_depth = ground_depth(al, apply_similarity(S, raw) if len(raw) else raw)
    # doming of the nadir block: the height residual after the fit against radius^2 from the
    # block centre (a bowl or dome from mis-modelled distortion), and the cameras' tilt
    nad = np.array([rows[n]["pass"] == "nadir" for n in names])
    dome_m, off_nadir_deg, true_off_deg = float("nan"), float("nan"), float("nan")
    if nad.sum() >= 10:
        rad2 = np.sum((tru[nad, :2] - tru[nad, :2].mean(axis=0)) ** 2, axis=1)
        dome_m = float(np.polyfit(rad2, (al - tru)[nad, 2], 1)[0] * 50.0**2)
        axis = [by_name[n].cam_from_world().rotation.matrix()[2] for n in np.array(names)[nad]]
        off_nadir_deg = float(
            np.median(np.degrees(np.arccos(np.clip(-np.array(axis)[:, 2], -1, 1))))
        )
        z_true = np.array([np.asarray(rows[n]["T_map_cam"])[2, 2] for n in np.array(names)[nad]])
        true_off_deg = float(np.median(np.degrees(np.arccos(np.clip(-z_true, -1, 1)))))
    depth_map, _ = ground_depth(est, raw)
    true_f = float(truth["camera"]["fx"])
    nominal_f = float(truth.get("nominal_camera", truth["camera"])["fx"])
    return {
        "registered": len(names),
        "total": len(rows),
        "cameras": focal_of(rec),
        "true_focal_px": true_f,
        "nominal_focal_px": nominal_f,
        "sim3_scale": s,
        "sim3_rms_m": float(np.sqrt(np.mean(res**2))),
        "horizontal_scale": h_scale,
        "vertical_scale": v_scale,
        "map_horizontal_scale": h_geo,
        "map_vertical_scale": v_geo,
        "ground_depth_ratio": depth_fit,
        "map_ground_depth_ratio": depth_map,
        "nadir_cameras_with_ground": n_depth,
        "num_points3D": len(raw),
        "dome_at_50m_m": dome_m,
        "nadir_off_nadir_deg": off_nadir_deg,
        "true_off_nadir_deg": true_off_deg,
        "S_truth_sfm": S,
        "offset_m": np.mean(tru - est, axis=0),
    }


def gcp_figures(site: Path) -> str:
    """The GCP georegistration's leave-one-out figures (SITE/sfm/report.json) and the placed
    targets against their true centres (SITE/truth/gcp_targets.json): what the survey error of
    the coordinates hides."""
    import pycolmap

    from virtr.io.gcp import read_gcp_list
    from virtr.reconstruct.gcp import GcpOptions, _place

    rep = json.loads((site / "sfm" / "report.json").read_text()).get("gcp") or {}
    if not rep:
        return "GCP: the model was not georegistered by GCPs"
    from virtr.reconstruct.gcp import gcp_summary

    truth = json.loads((site / "truth" / "gcp_targets.json").read_text())["targets"]
    true = {t["name"]: np.asarray(t["true_m"]) for t in truth}
    rec = pycolmap.Reconstruction(str(site / "sfm"))  # georegistered: site frame
    d = []
    for g in read_gcp_list(site / "images" / "gcp_list.txt").points:
        X = _place(rec, g, GcpOptions(), 1.0, {})[0]
        if X is not None:
            d.append(X - true[g.name])
    d = np.array(d).reshape(-1, 3)
    h = np.linalg.norm(d[:, :2], axis=1)
    return (
        gcp_summary(rep)
        + f"\nGCP targets placed by the georegistered model vs their true centres ({len(d)}): "
        f"horizontal RMS {100 * np.sqrt(np.mean(h**2)):.1f} cm, vertical mean "
        f"{100 * d[:, 2].mean():+.1f} cm, RMS {100 * np.sqrt(np.mean(d[:, 2] ** 2)):.1f} cm"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--density", type=float, default=0.05)
    ap.add_argument("--realism", choices=("ideal", "drone"), default="drone")
    ap.add_argument("--seed", type=int, default=0, help="realism seed")
    ap.add_argument("--site", type=Path, default=None, help="site folder to write (and keep)")
    ap.add_argument("--reuse", action="store_true", help="skip stages whose outputs exist")
    ap.add_argument("--mvs", action="store_true", help="also run MVS and the cloud accuracy")
    ap.add_argument("--nadir-only", action="store_true",
                    help="fly the nadir grid only (the flat nadir survey of the issue's "
                    "real photos; oblique views decouple focal from height)")  # fmt: skip
    ap.add_argument(
        "--camera-model",
        default=None,
        help="SfmConfig.camera_model (default: SfmConfig's, OPENCV; SIMPLE_RADIAL shows the "
        "bowl a one-term lens model leaves)",
    )
    ap.add_argument("--refine", choices=("auto", "yes", "no"), default="auto",
                    help="SfmConfig.refine_intrinsics")  # fmt: skip
    ap.add_argument("--hold-principal-point", action="store_true",
                    help="SfmConfig.refine_principal_point=False")  # fmt: skip
    for name in ("focal-error", "k1", "k2", "p1", "p2"):
        ap.add_argument(f"--{name}", type=float, default=None,
                        help=f"CameraRealism.{name.replace('-', '_')} (another lens)")  # fmt: skip
    ap.add_argument("--principal-offset", type=float, nargs=2, default=None, metavar=("X", "Y"),
                    help="CameraRealism.principal_offset (fractions of the size)")  # fmt: skip
    ap.add_argument("--gcp", type=int, default=0, metavar="N",
                    help="lay out N ground control targets (virtr survey --gcp N) and "
                    "georegister by them (virtr reconstruct --gcp) instead of the GPS")  # fmt: skip
    args = ap.parse_args()

    from virtr.reconstruct import SfmConfig, run_sfm
    from virtr.survey import SurveyConfig, run_survey
    from virtr.survey.gcp import GCP_LIST_FILE, GcpTargetConfig
    from virtr.survey.realism import CameraRealism
    from virtr.world.presets import build_world
    from virtr.world.store import save_world

    tmpdir = tempfile.TemporaryDirectory()
    site = args.site or Path(tmpdir.name) / "site"
    site.mkdir(parents=True, exist_ok=True)
    times: dict[str, float] = {}
    print(f"site {site}; cpu cores {os.cpu_count()}; realism {args.realism} seed {args.seed}")

    t0 = time.perf_counter()
    world = build_world("parking", 0)
    if not (args.reuse and (site / "truth" / "world.json").is_file()):
        save_world(world, site)
    times["world"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    if not (args.reuse and (site / "images" / "survey_summary.json").is_file()):
        real = CameraRealism.preset(args.realism, seed=args.seed)
        lens = {n: getattr(args, n) for n in ("focal_error", "k1", "k2", "p1", "p2")}
        if args.principal_offset is not None:
            lens["principal_offset"] = tuple(args.principal_offset)
        real = dataclasses.replace(real, **{k: v for k, v in lens.items() if v is not None})
        scfg = SurveyConfig(density=args.density, realism=real, forward=not args.nadir_only,
                            oblique=not args.nadir_only,
                            gcp=GcpTargetConfig(count=args.gcp))  # fmt: skip
        res = run_survey(site, scfg, world=world)
        f = res.figures
        print(f"survey: {f['num_photos']} photos {f['photos_per_pass']}, "
              f"GPS horizontal error RMS {f['gps_horizontal_error_rms_m']:.2f} m, "
              f"exposure {f['exposure_ev_range'][0]:+.2f}..{f['exposure_ev_range'][1]:+.2f} EV, "
              f"{f['ms_per_photo']:.0f} ms/photo")  # fmt: skip
        if "gcp" in f:
            print(f"survey: ground control {f['gcp']}")
    times["survey"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    if not (args.reuse and (site / "sfm" / "report.json").is_file()):
        refine = {"auto": None, "yes": True, "no": False}[args.refine]
        cfg = SfmConfig(
            max_image_size_px=960, max_num_features=2048, matcher="spatial",
            spatial_max_neighbors=15, spatial_max_distance_m=40.0, refine_intrinsics=refine,
        )  # fmt: skip
        if args.hold_principal_point:
            cfg = dataclasses.replace(cfg, refine_principal_point=False)
        if args.camera_model:
            cfg = dataclasses.replace(cfg, camera_model=args.camera_model)
        if args.gcp:
            cfg = dataclasses.replace(cfg, gcp_file=str(site / "images" / GCP_LIST_FILE))
        r = run_sfm(site, cfg)
        print("sfm:", r.summary().replace("\n", "\n  "))
    times["sfm"] = time.perf_counter() - t0

    if args.gcp:
        print(gcp_figures(site))
    fig = scale_figures(site)
    for model, f_px, params in fig["cameras"]:
        print(f"camera {model}: focal {f_px:.2f} px = "
              f"{100 * (f_px / fig['true_focal_px'] - 1):+.2f} % vs truth "
              f"{fig['true_focal_px']:.2f} px, {100 * (f_px / fig['nominal_focal_px'] - 1):+.2f}"
              f" % vs EXIF {fig['nominal_focal_px']:.2f} px; params {params}")  # fmt: skip
    print(f"georegistered map vs truth (camera centres, centred, no fit): horizontal scale "
          f"{100 * (fig['map_horizontal_scale'] - 1):+.3f} %, vertical scale "
          f"{100 * (fig['map_vertical_scale'] - 1):+.3f} %, ground depth under the nadir "
          f"cameras {100 * (fig['map_ground_depth_ratio'] - 1):+.2f} %")  # fmt: skip
    print(f"nadir block: height residual after the fit {fig['dome_at_50m_m']:+.2f} m at 50 m "
          f"from its centre (doming), SfM cameras {fig['nadir_off_nadir_deg']:.2f} deg off "
          f"nadir (truth {fig['true_off_nadir_deg']:.2f} deg)")  # fmt: skip
    print(f"registered {fig['registered']}/{fig['total']}; Sim(3) to the true centres: scale "
          f"{fig['sim3_scale']:.5f}, RMS {fig['sim3_rms_m']:.3f} m; after it horizontal scale "
          f"{100 * (fig['horizontal_scale'] - 1):+.3f} %, vertical scale "
          f"{100 * (fig['vertical_scale'] - 1):+.3f} %; ground depth under nadir cameras "
          f"{100 * (fig['ground_depth_ratio'] - 1):+.2f} % vs truth "
          f"({fig['nadir_cameras_with_ground']} cameras, "
          f"{fig['num_points3D']} points)")  # fmt: skip
    acc = None
    if args.mvs:
        from bench_recon_parking import accuracy
        from virtr.core.sim3 import apply_similarity
        from virtr.reconstruct.mvs import MvsConfig, run_mvs
        from virtr.reconstruct.products import load_recon

        t0 = time.perf_counter()
        if args.reuse and (site / "recon" / "recon.json").is_file():
            cloud = load_recon(site, verify=False).recon.points_m
            print("mvs (reused)")
        else:
            m = run_mvs(site, MvsConfig())
            times["mvs"] = time.perf_counter() - t0
            print("mvs:", m.summary().replace("\n", "\n  "))
            cloud = m.recon.points_m
        acc = accuracy(cloud, world)
        comp = acc.get("completeness", float("nan"))
        off = fig["offset_m"]
        print(f"cloud to truth (delivered map): median {acc['median_m']:.4f} m, p90 "
              f"{acc['p90_m']:.4f} m, ground completeness along the route {comp:.3f}; mean "
              f"camera offset truth - map ({off[0]:+.2f}, {off[1]:+.2f}, "
              f"{off[2]:+.2f}) m")  # fmt: skip
        fa = accuracy(apply_similarity(fig["S_truth_sfm"], cloud), world)
        print(f"cloud to truth after the cameras' Sim(3) fit (offset and scale removed, as the "
              f"issue compared real clouds): median {fa['median_m']:.4f} m, p90 "
              f"{fa['p90_m']:.4f} m, completeness {fa.get('completeness', 0):.3f}")  # fmt: skip
    total = sum(v for k, v in times.items() if k != "world")
    print("stage seconds:", {k: round(v, 1) for k, v in times.items()},
          f"pipeline total {total:.0f} s (a shared 2-core machine: pessimistic)")  # fmt: skip
    f_err = max(abs(f / fig["true_focal_px"] - 1) * 100 for _, f, _ in fig["cameras"])
    verdict = {
        "focal_pct": f_err <= BAR["focal_pct"],
        "scale_pct": np.nanmax([abs(fig["map_horizontal_scale"] - 1),
                                abs(fig["map_vertical_scale"] - 1),
                                abs(fig["map_ground_depth_ratio"] - 1)]) * 100 <= BAR["scale_pct"],
        "total_s": total <= BAR["total_s"],
    }  # fmt: skip
    if acc is not None:
        verdict["median_m"] = acc["median_m"] <= BAR["median_m"]
        verdict["p90_m"] = acc["p90_m"] <= BAR["p90_m"]
    bar = dict(BAR)
    if args.gcp:  # the checkpoint bar (set for COPR) on RTK-grade coordinates
        loo = json.loads((site / "sfm" / "report.json").read_text()).get("gcp") or {}
        bar["gcp_loo_m"] = GCP_LOO_BAR_M
        verdict["gcp_loo_m"] = (loo.get("loo_rms_m") or np.inf) <= GCP_LOO_BAR_M
    print("bar:", bar, "pass:", verdict)


if __name__ == "__main__":
    main()
