"""``virtr reconstruct``: photographs -> SfM -> dense products in SITE/recon (or import them)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from virtr.cli.common import (
    ERROR_PRESET_NAMES,
    bounded_float,
    non_negative_float,
    positive_float,
    write_summary,
)

BACKENDS = ("sfm", "mvs", "nerfstudio", "import", "model")
CAMERA_MODELS = ("OPENCV", "FULL_OPENCV", "RADIAL", "SIMPLE_RADIAL", "PINHOLE", "SIMPLE_PINHOLE")
"""``--camera-model`` choices: ``virtr.reconstruct.config.CAMERA_MODELS`` (not imported here: the
CLI starts without numpy; a test checks that the two agree)."""


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``reconstruct`` to the top-level parser."""
    p = sub.add_parser(
        "reconstruct",
        help="structure from motion with georegistration, then a dense backend, into SITE/recon",
        description=(
            "sfm: COLMAP (pycolmap, CPU) on SITE/images with EXIF GPS -> a metric, z-up model "
            "in the site frame in SITE/sfm. mvs / nerfstudio: SfM (unless --reuse-sfm), then "
            "CPU multi-view stereo or nerfacto -> SITE/recon. import: bring a cloud and/or mesh "
            "made by another tool (nerfstudio export, OpenDroneMap, any file with a CRS) into "
            "SITE/recon. model: "
            "a fast reconstruction-error model of the twin (visible surfaces, noise, drift, "
            "scale, holes, floaters) with its exact mapping to the truth in SITE/truth. Every "
            "run writes summary.json in the folder it produced."
        ),
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    p.add_argument("--site", type=Path, required=True, help="site folder")
    p.add_argument("--backend", choices=BACKENDS, required=True, help="what to run")
    s = p.add_argument_group("structure from motion")
    s.add_argument(
        "--max-image-size",
        type=int,
        default=1600,
        help="longest image side used for features, pixels",
    )
    s.add_argument("--max-features", type=int, default=8192, help="SIFT features per image")
    s.add_argument(
        "--matcher",
        choices=["auto", "exhaustive", "sequential", "spatial"],
        default="auto",
        help="auto: exhaustive up to 60 photos, then spatial from GPS",
    )
    s.add_argument(
        "--mapper",
        choices=["incremental", "global"],
        default="incremental",
        help="incremental (COLMAP) or global (GLOMAP: faster on large connected sets)",
    )
    s.add_argument(
        "--refine-intrinsics",
        choices=["auto", "yes", "no"],
        default="auto",
        help="refine focal length and distortion (auto: yes for real photos, no for the "
        "twin's rendered ones, whose EXIF intrinsics are exact)",
    )
    s.add_argument(
        "--camera",
        type=Path,
        default=None,
        help="calibrated camera for all photos (OpenCV YAML/JSON or COLMAP cameras.txt); "
        "its intrinsics are held",
    )
    s.add_argument(
        "--camera-model",
        choices=CAMERA_MODELS,
        default="OPENCV",
        help="COLMAP camera model SfM refines: OPENCV (radial k1 k2 and tangential p1 p2, "
        "for drone lenses); SIMPLE_RADIAL has one radial term",
    )
    s.add_argument(
        "--focal-policy",
        choices=["auto", "hold", "refine"],
        default="auto",
        help="auto: hold the focal length at its EXIF/camera prior while mapping and free it "
        "at the end only if oblique views decouple it from the flying height",
    )
    s.add_argument(
        "--reuse-sfm",
        action="store_true",
        help="mvs/nerfstudio: use the existing SITE/sfm instead of running SfM again; sfm "
        "with --gcp: georegister the existing SITE/sfm by the GCPs without re-running SfM",
    )
    s.add_argument(
        "--gcp",
        type=Path,
        default=None,
        help="ground control points (OpenDroneMap gcp_list.txt): georegister by them "
        "instead of EXIF GPS, with leave-one-out checkpoint residuals",
    )
    s.add_argument(
        "--gcp-checkpoints",
        default="",
        metavar="NAMES",
        help="comma-separated GCP names held out of the fit as checkpoints",
    )
    s.add_argument(
        "--gcp-threshold",
        type=positive_float,
        default=1.0,
        help="largest horizontal residual of a GCP the robust fit keeps, metres (raise it "
        "for GCPs surveyed with a handheld GPS)",
    )
    s.add_argument(
        "--gcp-heights",
        choices=["auto", "known", "unknown"],
        default="auto",
        help="unknown: level by the ground and fit east/north only (auto: unknown when all "
        "heights in the file are 0)",
    )
    s.add_argument(
        "--no-gcp-bundle-adjust",
        action="store_true",
        help="with GCP heights, georegister by the similarity alone instead of also "
        "bundle-adjusting the model with the control points held at their survey (which "
        "unbends a bowed block)",
    )
    s.add_argument(
        "--takeoff-altitude",
        type=float,
        default=None,
        metavar="M",
        help="altitude of the ground at the take-off point from a survey mark or map, metres "
        "(datum of the photos' GPS): takes the barometer's offset off the GPS altitudes "
        "(via DJI RelativeAltitude) and checks the map's height against it (default: the "
        "twin survey's notes, else unchecked)",
    )
    s.add_argument(
        "--mvs-scale",
        type=positive_float,
        default=0.5,
        help="mvs: resize factor of the photos before stereo (the main CPU knob)",
    )
    s.add_argument(
        "--mvs-depth-stretch",
        type=bounded_float(0.0, 1.0, hi_open=True),
        default=0.25,
        help="mvs: the stereo search covers each pair's sparse depths widened by this fraction "
        "either way (default 0.25: reaches walls and roofs above textured ground; 0 on a flat "
        "site with nothing standing: on the 14 Seneca photos 0.25 let 0.46 %% gross outliers "
        "in, 0 none)",
    )
    s.add_argument(
        "--reference-cloud",
        type=Path,
        default=None,
        help="without GPS: recover scale and pose by ICP against this cloud (PLY, "
        "site frame, metres)",
    )
    i = p.add_argument_group("import (--backend import)")
    i.add_argument("--cloud", type=Path, default=None, help="cloud file: PLY, PCD, LAS or LAZ")
    i.add_argument("--mesh", type=Path, default=None, help="mesh file: OBJ (+MTL), GLB or PLY")
    i.add_argument(
        "--frame",
        default="auto",
        choices=["auto", "site", "crs", "nerfstudio", "odm", "colmap"],
        help="frame of the files' coordinates (auto: from the options and headers)",
    )
    i.add_argument("--crs", default=None, help="CRS of the files, e.g. EPSG:32617 (UTM 17N)")
    i.add_argument(
        "--offset",
        type=float,
        nargs=3,
        metavar=("E", "N", "U"),
        default=None,
        help="offset added to file coordinates before the CRS, metres",
    )
    i.add_argument(
        "--nerfstudio",
        type=Path,
        default=None,
        help="nerfstudio output folder or its dataparser_transforms.json",
    )
    i.add_argument(
        "--ns-world-frame",
        action="store_true",
        default=None,
        help="the nerfstudio cloud was exported with --save-world-frame",
    )
    i.add_argument(
        "--colmap-to-site",
        type=Path,
        default=None,
        help="4x4 similarity JSON from the COLMAP frame to the site frame (default: "
        "identity when SITE/sfm was made by virtr)",
    )
    i.add_argument("--odm", type=Path, default=None, help="OpenDroneMap project folder")
    i.add_argument(
        "--voxel",
        type=non_negative_float,
        default=0.0,
        help="voxel size to downsample the imported cloud, metres (0: keep all)",
    )
    n = p.add_argument_group("nerfstudio (--backend nerfstudio; needs `pip install virtr[nerf]`)")
    n.add_argument(
        "--ns-bin", type=Path, default=None, help="folder holding ns-train etc. (default: PATH)"
    )
    n.add_argument("--iterations", type=int, default=30000, help="nerfacto training iterations")
    n.add_argument(
        "--device",
        choices=["auto", "cuda", "cpu"],
        default="auto",
        help="training device (auto: CUDA when available)",
    )
    m = p.add_argument_group(
        "reconstruction-error model (--backend model, twin only; the options below override "
        "the preset's values, None = the preset's)"
    )
    m.add_argument(
        "--error-preset",
        choices=ERROR_PRESET_NAMES,
        default="ideal",
        help="measured error model (virtr.reconstruct.error_presets): ideal (the model's "
        "historical 5 cm defaults), photogrammetry (fitted to virtr's SfM+MVS on the realistic "
        "drone survey), photogrammetry-simple-radial (the same with a one-term lens model: a "
        "bowl of 20 cm), nerf (noise and floaters of a CPU nerfacto run; no GPU run measured)",
    )
    m.add_argument(
        "--point-spacing",
        type=bounded_float(0.01, 10.0, "m"),
        default=None,
        help="spacing of the sampled cloud, metres (preset: 0.1)",
    )
    m.add_argument(
        "--noise",
        type=non_negative_float,
        default=None,
        help="Gaussian noise sigma along the surface normal, metres, on every surface class "
        "(replaces the preset's per-class noise)",
    )
    m.add_argument(
        "--drift-amplitude",
        type=non_negative_float,
        default=None,
        help="bound of the smooth low-frequency deformation per axis, metres",
    )
    m.add_argument(
        "--drift-wavelength",
        type=positive_float,
        default=None,
        help="wavelength of the deformation, metres",
    )
    m.add_argument(
        "--scale-error",
        type=float,
        default=None,
        help="global scale error about the scene centre (0.01 = +1 %%)",
    )
    m.add_argument(
        "--holes",
        type=non_negative_float,
        default=None,
        help="share of the surface removed in round holes, 0..1 (replaces the preset's "
        "per-class holes)",
    )
    m.add_argument(
        "--floaters",
        type=non_negative_float,
        default=None,
        help="outlier points added, as a share of the cloud",
    )
    m.add_argument("--seed", type=int, default=0, help="seed of the error model")
    p.add_argument(
        "--dsm-resolution",
        type=positive_float,
        default=0.2,
        help="cell size of the DSM / heightfield and orthophoto, metres",
    )
    p.set_defaults(func=run_reconstruct)


def _run_sfm(args: argparse.Namespace) -> tuple[Path, dict[str, Any], Any]:
    from virtr.reconstruct import SfmConfig, run_sfm

    cfg = SfmConfig(
        max_image_size_px=args.max_image_size,
        max_num_features=args.max_features,
        matcher=args.matcher,
        mapper=args.mapper,
        refine_intrinsics={"auto": None, "yes": True, "no": False}[args.refine_intrinsics],
        reference_cloud=str(args.reference_cloud) if args.reference_cloud else None,
        gcp_file=str(args.gcp) if args.gcp else None,
        camera_file=str(args.camera) if args.camera else None,
        focal_policy=args.focal_policy,
        camera_model=args.camera_model,
        gcp_checkpoints=tuple(n.strip() for n in args.gcp_checkpoints.split(",") if n.strip()),
        gcp_heights=args.gcp_heights,
        gcp_inlier_threshold_m=args.gcp_threshold,
        gcp_bundle_adjust=not args.no_gcp_bundle_adjust,
        takeoff_altitude_m=args.takeoff_altitude,
    )
    listed = Path(args.site) / "images" / "gcp_list.txt"
    if args.gcp is None and listed.is_file():
        print(
            f"note: {listed} is there but not used: the map is georegistered by the photos' GPS; "
            f"give --gcp {listed} to georegister it by those ground control points"
        )
    if args.reuse_sfm and args.backend == "sfm" and args.gcp is not None:
        from virtr.reconstruct.gcp_site import regeoregister_sfm

        result = regeoregister_sfm(args.site, cfg)
    else:
        result = run_sfm(args.site, cfg)
    print(result.summary())
    return Path(result.sfm_dir), result.to_dict(), cfg


def _run_import(args: argparse.Namespace) -> tuple[Path, dict[str, Any], Any]:
    from virtr.reconstruct.import_backend import ImportConfig, ImportSource, import_reconstruction

    source = ImportSource(
        frame=args.frame,
        crs=args.crs,
        offset_m=tuple(args.offset) if args.offset else None,
        nerfstudio=args.nerfstudio,
        ns_cloud_world_frame=args.ns_world_frame,
        colmap_to_site=args.colmap_to_site,
        odm=args.odm,
    )
    cfg = ImportConfig(voxel_size_m=args.voxel, dsm_resolution_m=args.dsm_resolution)
    result = import_reconstruction(args.site, args.cloud, args.mesh, source, cfg)
    for w in result.warnings:
        print(f"warning: {w}")
    print(f"imported {len(result.recon.points_m):,} points -> {result.recon_dir}")
    return Path(result.recon_dir), result.to_dict(), cfg


def _run_model(args: argparse.Namespace) -> tuple[Path, dict[str, Any], Any]:
    from virtr.core.config import replace_checked
    from virtr.reconstruct.error_presets import error_preset
    from virtr.reconstruct.model_backend import run_model_backend

    cfg = error_preset(
        args.error_preset,
        point_spacing_m=args.point_spacing,
        noise_sigma_m=args.noise,
        drift_amplitude_m=args.drift_amplitude,
        drift_wavelength_m=args.drift_wavelength,
        scale_error=args.scale_error,
        hole_fraction=args.holes,
        floater_fraction=args.floaters,
    )
    # the products' grid is not an error parameter: not recorded as an override
    cfg = replace_checked(cfg, dsm_resolution_m=args.dsm_resolution)
    result = run_model_backend(args.site, cfg, seed=args.seed)
    f = result.figures
    got = float(f.get("point_spacing_m") or 0.0)
    if got > 1.05 * cfg.point_spacing_m:  # capped at max_points: say what was done instead
        print(f"note: --point-spacing {cfg.point_spacing_m:g} m would exceed {cfg.max_points:,} "
              f"points; the cloud was sampled {got:.3f} m apart instead")  # fmt: skip
    acc = f.get("accuracy", f)
    if "accuracy_median_m" in acc:
        print(
            f"cloud-to-truth median {acc['accuracy_median_m'] * 100:.1f} cm, "
            f"p90 {acc['accuracy_p90_m'] * 100:.1f} cm"
        )
    over = f", overriding {', '.join(cfg.preset_overrides)}" if cfg.preset_overrides else ""
    print(f"error preset {cfg.preset}{over}")
    print(f"model reconstruction -> {result.recon_dir}, mapping {result.mapping_path}")
    return Path(result.recon_dir), f, cfg


def _sfm_first(args: argparse.Namespace) -> dict[str, Any]:
    """Run SfM unless --reuse-sfm finds a model; its figures go into the dense summary."""
    if args.reuse_sfm and (args.site / "sfm" / "report.json").is_file():
        return json.loads((args.site / "sfm" / "report.json").read_text())
    _, figures, _ = _run_sfm(args)
    return figures


def _run_mvs(args: argparse.Namespace) -> tuple[Path, dict[str, Any], Any]:
    from virtr.reconstruct.mvs import run_mvs
    from virtr.reconstruct.mvs_config import MvsConfig

    sfm = _sfm_first(args)
    cfg = MvsConfig(image_scale=args.mvs_scale, depth_stretch=args.mvs_depth_stretch)
    result = run_mvs(args.site, cfg)
    for w in result.warnings:
        print(f"warning: {w}")
    print(result.summary())
    return Path(result.recon_dir), {"sfm": sfm, "mvs": result.figures}, cfg


def _run_nerfstudio(args: argparse.Namespace) -> tuple[Path, dict[str, Any], Any]:
    import dataclasses

    from virtr.reconstruct.nerfstudio_backend import NerfstudioConfig, run_nerfstudio_backend

    cfg = NerfstudioConfig(
        ns_bin_dir=str(args.ns_bin) if args.ns_bin else None,
        max_num_iterations=args.iterations,
        device=args.device,
    )
    sfm = _sfm_first(args)
    result = run_nerfstudio_backend(args.site, cfg)
    figures = {k: v for k, v in dataclasses.asdict(result).items() if k != "commands"}
    figures["sfm"] = sfm
    print(f"nerfstudio: {result.num_points:,} points on {result.device} -> {result.recon_dir}")
    return Path(result.recon_dir), figures, cfg


def run_reconstruct(args: argparse.Namespace) -> int:
    """Dispatch to the backend; write summary.json into the folder it produced."""
    runners = {
        "sfm": _run_sfm,
        "mvs": _run_mvs,
        "import": _run_import,
        "model": _run_model,
        "nerfstudio": _run_nerfstudio,
    }
    from virtr.cli.common import check_output_dir

    for d in (args.site, args.site / "sfm", args.site / "recon"):  # writable, before any work
        check_output_dir(d, "--site")
    out, figures, cfg = runners[args.backend](args)
    write_summary(out, f"reconstruct --backend {args.backend}", figures, cfg)
    print(f"summary: {out / 'summary.json'}")
    return 0
