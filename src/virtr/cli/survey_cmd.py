"""``virtr survey``: fly the UAV survey over the twin and render its photographs."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from virtr.cli.common import (
    bounded_float,
    bounded_int,
    check_output_dir,
    check_site_dir,
    path_arg,
    seed_int,
    write_summary,
)


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``survey`` to the top-level parser."""
    p = sub.add_parser(
        "survey",
        help="render the UAV survey photos (JPEG + EXIF GPS) of SITE's world into SITE/images",
        description=(
            "Plan the paper's flight over SITE's ground-truth world (nadir grid at ~20 m, "
            "forward-looking passes at 5 and 10 m along the default route, a 45 deg oblique "
            "orbit at ~15 m; a photo every 0.5 m at 2.5 Hz, 84 deg FOV), render each photo from "
            "the mesh and write SITE/images/*.jpg with EXIF GPS, DJI XMP tags and "
            "SITE/truth/survey_cameras.json (true cameras). The default --realism drone renders "
            "what a real drone camera gives: true intrinsics off the EXIF values (focal +2 %, "
            "principal point, lens distortion), vignetting, noise, motion blur, auto-exposure, "
            "1-3 m GPS error, barometric altitude with an offset; --realism ideal renders exact "
            "pinhole photos with exact GPS. Writes SITE/images/summary.json."
        ),
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    p.add_argument("--site", type=path_arg, required=True, help="site folder made by `virtr world`")
    p.add_argument(
        "--density",
        type=bounded_float(0.0, 4.0, lo_open=True),
        default=1.0,
        help="photo density along the flight lines (1: every 0.5 m; 0.05: every 10 m, ~290 "
        "photos on parking, a CPU budget)",
    )
    p.add_argument("--width", type=bounded_int(16, 8192, "px"), default=960, help="image width, px")
    p.add_argument(
        "--height", type=bounded_int(16, 8192, "px"), default=540, help="image height, px"
    )
    p.add_argument(
        "--hfov",
        type=bounded_float(1.0, 170.0, "deg"),
        default=84.0,
        help="horizontal FOV, degrees",
    )
    p.add_argument(
        "--realism",
        choices=("drone", "ideal"),
        default="drone",
        help="camera and GNSS realism preset (virtr.survey.realism): drone = a small DJI-class "
        "camera with standalone GPS; ideal = exact pinhole, exact GPS (SfM then holds the "
        "intrinsics)",
    )
    p.add_argument("--seed", type=seed_int, default=0, help="seed of the realism's random draws")
    p.add_argument("--no-nadir", action="store_true", help="skip the nadir grid at ~20 m")
    p.add_argument("--no-forward", action="store_true", help="skip the forward-looking passes")
    p.add_argument("--no-oblique", action="store_true", help="skip the 45 deg oblique orbit")
    p.add_argument(
        "--gcp",
        type=bounded_int(0, 100, "targets"),
        default=0,
        metavar="N",
        help="lay out N ground control targets on open ground, survey them (RTK: 2 cm "
        "horizontal, 3 cm vertical) and mark them in the photos: SITE/images/gcp_list.txt "
        "(OpenDroneMap format) for `virtr reconstruct --gcp` (default 0: none)",
    )
    p.add_argument(
        "--overwrite",
        action="store_true",
        help="replace a survey flown with other settings; the old photos move to "
        "SITE/backups/<UTC time>-survey/ (a reconstruction made from them is then out of date)",
    )
    p.set_defaults(func=run_survey_cmd)


def run_survey_cmd(args: argparse.Namespace) -> int:
    """Parse -> SurveyConfig -> run_survey -> SITE/images/summary.json."""
    from virtr.cli.guards import request_sha256
    from virtr.core.config import config_to_dict
    from virtr.core.errors import DataError, InputError
    from virtr.io.backup import keep_replaced
    from virtr.survey import SurveyConfig, run_survey
    from virtr.survey.gcp import GCP_LIST_FILE, TRUTH_FILE, GcpTargetConfig
    from virtr.survey.realism import CameraRealism

    site = check_site_dir(args.site)
    if not (site / "truth" / "world.json").is_file():
        raise DataError(
            f"{site} has no ground-truth world to fly over ({site / 'truth'} has no world.json);"
            f" make one with `virtr world --out {site}`, or put real photos in {site / 'images'}"
        )
    check_output_dir(site / "images", "--site")
    if args.no_nadir and args.no_forward and args.no_oblique:
        raise InputError("nothing to fly: drop one of --no-nadir, --no-forward, --no-oblique")

    cfg = SurveyConfig(
        realism=CameraRealism.preset(args.realism, seed=args.seed),
        density=args.density,
        width_px=args.width,
        height_px=args.height,
        hfov_deg=args.hfov,
        nadir=not args.no_nadir,
        forward=not args.no_forward,
        oblique=not args.no_oblique,
        gcp=GcpTargetConfig(count=args.gcp),
    )

    def progress(done: int, total: int) -> None:
        if sys.stderr.isatty() and (done % 10 == 0 or done == total):
            print(f"\rrendering photo {done}/{total}", end="", file=sys.stderr, flush=True)

    request = request_sha256({"config": config_to_dict(cfg), "world": _world_sha(site)})
    images = site / "images"
    replace: list[Path] = []
    if images.is_dir() and any(images.iterdir()) and _previous_request(images) != request:
        if not args.overwrite:
            raise InputError(
                f"{images} already holds a survey flown with other settings (or other photos); "
                "pass --overwrite to replace it (the old photos move to SITE/backups/; a "
                "reconstruction made from them is then out of date), or use another site folder"
            )
        replace = [images, site / "truth" / "survey_cameras.json", site / "truth" / TRUTH_FILE]
    with keep_replaced(site, "survey", move=replace) as backup:
        result = run_survey(site, cfg, progress=progress)
        if sys.stderr.isatty():
            print(file=sys.stderr)
        write_summary(result.images_dir, "survey", {**result.figures, "request": request}, cfg)
    if backup.saved:
        print(f"replaced: the previous photos are kept in {backup.folder}")
    f = result.figures
    print(
        f"{result.num_photos} photos ({args.realism} realism, seed {args.seed}, GPS error RMS "
        f"{f['gps_horizontal_error_rms_m']:.2f} m) -> {result.images_dir}, true cameras "
        f"{result.cameras_path}"
    )
    if "gcp" in f:
        g, gcp_file = f["gcp"], result.images_dir / GCP_LIST_FILE
        print(
            f"{g['targets']} ground control targets, {g['marks']} marks "
            f"({min(g['marks_per_target'])}-{max(g['marks_per_target'])} per target) -> "
            f"{gcp_file}; reconstruct with "
            f"`virtr reconstruct --site {site} --backend sfm --gcp {gcp_file}`"
        )
    return 0


def _world_sha(site: Path) -> str | None:
    from virtr.io.provenance import source_hash

    return source_hash(site, "truth")


def _previous_request(images: Path) -> str | None:
    """The request recorded by the `virtr survey` run that wrote ``images`` (None: unknown)."""
    import json

    try:
        figures = json.loads((images / "summary.json").read_text()).get("figures", {})
        return figures.get("request") if isinstance(figures, dict) else None
    except (OSError, ValueError, AttributeError):
        return None
