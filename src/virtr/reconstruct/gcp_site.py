"""Ground control points on a site: georegister the SfM model of SITE/sfm by a gcp_list.txt,
during :func:`virtr.reconstruct.run_sfm` or afterwards on the model already there.

Example:
    >>> from virtr.reconstruct import SfmConfig
    >>> cfg = SfmConfig(gcp_file="gcp_list.txt", gcp_checkpoints=("gcp03",))
    >>> result = regeoregister_sfm("my_site", cfg)  # doctest: +SKIP
    >>> result.gcp["loo_rms_m"]  # doctest: +SKIP
"""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

import numpy as np

from virtr.core.config import config_to_dict
from virtr.core.errors import DataError
from virtr.io.atomic import atomic_dir, write_json
from virtr.reconstruct.gcp import georegister_by_gcps
from virtr.reconstruct.report import SfmResult

MODEL_FILES = ("cameras.bin", "images.bin", "points3D.bin", "rigs.bin", "frames.bin")


def georegister_site_model(site: Path, rec, config, warnings: list[str]) -> dict:
    """Georegister ``rec`` in place by ``config.gcp_file``; the alignment fields of SfmResult.

    The site's geo origin is read from SITE/site.json, or set to the points' centroid (height
    0 when their heights are unknown) and written there.

    Raises:
        DataError / InputError: see :func:`read_gcp_list` and :func:`georegister_by_gcps`.
    """
    from virtr.io.gcp import read_gcp_list
    from virtr.reconstruct.photos import load_or_create_geo_origin
    from virtr.reconstruct.sfm_georegister import apply_sim3

    gcps = read_gcp_list(config.gcp_file)
    llh = gcps.wgs84_llh()
    src = f"centroid of the ground control points in {gcps.path.name} (virtr.reconstruct)"
    origin, _ = load_or_create_geo_origin(site, llh, write=False, source=src)
    S, report = georegister_by_gcps(rec, gcps, origin, config.gcp_options())
    load_or_create_geo_origin(site, llh, source=src)
    apply_sim3(rec, S)
    gcp = report.to_dict()
    role = {p.name: p.role for p in report.points}
    if report.heights_known and config.gcp_bundle_adjust:
        gcp["bundle_adjustment"], role, S2 = _adjust(rec, gcps, origin, report, config)
        S = S2 @ S
    for p in report.points:
        if role[p.name] in ("skipped", "outlier"):  # the role after the adjustment's re-fits
            why = p.reason if role[p.name] == p.role else ""
            warnings.append(f"GCP {p.name} {role[p.name]}: {why or 'residual above threshold'}")
    if not report.heights_known:
        warnings.append(
            "GCP heights unknown: the model was levelled by its ground plane; site heights are "
            "relative to the control points' median ground (z = 0), not ellipsoidal"
        )
    return dict(
        georegistered=True,
        scale_known=True,
        alignment="gcp",
        T_site_sfm=S,
        scale=report.scale,
        gps_residuals_m={},
        gps_outliers=(),
        gps_rms_m=float("nan"),
        gps_median_m=float("nan"),
        gps_max_m=float("nan"),
        gcp=gcp,
    )


GCP_ADJUST_ROUNDS = 3
"""Most GCP bundle adjustments: after each, the similarity is fitted again on the adjusted
model, and a round follows while it admits control points the bent model had rejected."""


def _adjust(rec, gcps, origin, report, config) -> tuple[dict, dict[str, str], np.ndarray]:
    """The GCP bundle adjustment of the georegistered ``rec`` (in place) by the fit's control
    points (inliers only, never checkpoints), in rounds (:data:`GCP_ADJUST_ROUNDS`).

    Returns:
        The figures (per round; every point's residual after the last: a true check for
        checkpoints, a fit residual for controls), each point's final role, and the (4, 4)
        similarity the re-fits moved the model by.
    """
    from virtr.core.geo import geodetic_to_enu
    from virtr.reconstruct.gcp import finite_rms, georegister_by_gcps
    from virtr.reconstruct.gcp_ba import GcpAdjustOptions, GcpControl, adjust_to_gcps
    from virtr.reconstruct.sfm_georegister import apply_sim3

    site_m = geodetic_to_enu(gcps.wgs84_llh(), origin.lat_deg, origin.lon_deg, origin.alt_m)
    role = {p.name: p.role for p in report.points}
    first = {p.name for p in report.points if p.role == "control"}
    focal0 = {cid: float(cam.mean_focal_length()) for cid, cam in rec.cameras.items()}
    opts = GcpAdjustOptions(
        refine_principal_point=config.refine_principal_point, num_threads=config.num_threads
    )
    rounds, S_total = [], np.eye(4)
    for _ in range(GCP_ADJUST_ROUNDS):
        controls = [
            GcpControl(g.name, xyz, tuple((o.image, o.px) for o in g.observations))
            for g, xyz in zip(gcps.points, site_m, strict=True)
            if role.get(g.name) == "control"
        ]
        rounds.append(adjust_to_gcps(rec, controls, opts))
        S, again = georegister_by_gcps(rec, gcps, origin, config.gcp_options())
        apply_sim3(rec, S)
        S_total = S @ S_total
        grown = {p.name for p in again.points if p.role == "control"} - {c.name for c in controls}
        role = {p.name: p.role for p in again.points}
        if not grown:
            break
    after = {  # the last re-fit placed every point in the adjusted model already
        p.name: {"horizontal_m": p.horizontal_m, "vertical_m": p.vertical_m}
        for p in again.points
        if p.role in ("control", "checkpoint") and np.isfinite(p.horizontal_m)
    }
    figures: dict = {
        "rounds": rounds,
        "controls": sorted(n for n in role if role[n] == "control"),
        "readmitted": sorted(n for n in role if role[n] == "control" and n not in first),
        "marks": rounds[-1]["marks"],
        "mark_reprojection_px": {
            "before_median": rounds[0]["mark_reprojection_px"]["before_median"],
            "after_median": rounds[-1]["mark_reprojection_px"]["after_median"],
        },
        "focal_change_pct": {
            str(cid): round(100.0 * (float(cam.mean_focal_length()) / focal0[cid] - 1), 4)
            for cid, cam in rec.cameras.items()
        },
    }
    for r in ("control", "checkpoint"):
        h = [after[n]["horizontal_m"] for n in after if role[n] == r]
        v = [after[n]["vertical_m"] for n in after if role[n] == r]
        hv = {"horizontal": finite_rms(h), "vertical": finite_rms(v)}
        figures[f"{r}_rms_after_m"] = {k: (x if np.isfinite(x) else None) for k, x in hv.items()}
    figures["residuals_after_m"] = after
    return figures, role, S_total


def regeoregister_sfm(site_dir: str | os.PathLike[str], config) -> SfmResult:
    """Georegister the existing SITE/sfm model by ``config.gcp_file`` (no SfM re-run).

    The model is transformed from its current frame; ``T_site_sfm`` stays relative to the
    mapper's original frame (the new fit composed with the old one). SITE/sfm is replaced
    atomically, its report.json updated (registration figures kept).

    Raises:
        DataError: no SfM model in SITE/sfm (run ``virtr reconstruct --backend sfm`` first),
            or the GCP georegistration failed.
    """
    import pycolmap

    from virtr.core.sim3 import decompose_similarity

    site = Path(site_dir)
    sfm = site / "sfm"
    if not (sfm / "report.json").is_file() or not (sfm / "images.bin").is_file():
        raise DataError(
            f"no SfM model in {sfm}; run `virtr reconstruct --backend sfm --gcp FILE` first "
            "(without --reuse-sfm)"
        )
    old = json.loads((sfm / "report.json").read_text())
    rec = pycolmap.Reconstruction(str(sfm))
    keep = ("SCALE UNKNOWN", "GCP", "GPS", "aligned to the reference")
    warnings = [w for w in old.get("warnings", []) if not w.startswith(keep)]
    align = georegister_site_model(site, rec, config, warnings)
    T = align["T_site_sfm"] @ np.asarray(old.get("T_site_sfm", np.eye(4)), dtype=np.float64)
    align["T_site_sfm"] = T
    align["scale"] = decompose_similarity(T)[0]
    # sfm_dir is this site's, not the one report.json was first written in (a copied site)
    result = SfmResult.from_dict({**old, **align, "sfm_dir": str(sfm), "warnings": warnings})
    with atomic_dir(sfm) as tmp:
        for p in sfm.iterdir():
            if p.name not in MODEL_FILES and p.is_file():
                shutil.copy2(p, tmp / p.name)
        rec.write(tmp)
        write_json(tmp / "T_site_sfm.json", _transform_doc(result))
        write_json(tmp / "config.json", {**old_config(sfm), "gcp": config_to_dict(config)})
        write_json(tmp / "report.json", result.to_dict())
    from virtr.reconstruct.sfm import with_selfcheck

    return with_selfcheck(site, result)


def old_config(sfm: Path) -> dict:
    """SITE/sfm/config.json as a dict ({} when missing or unreadable)."""
    try:
        return json.loads((sfm / "config.json").read_text())
    except (OSError, ValueError):
        return {}


def _transform_doc(r: SfmResult) -> dict:
    return {
        "T_site_sfm": r.T_site_sfm,
        "scale": r.scale,
        "alignment": r.alignment,
        "convention": "p_site = T_site_sfm[:3, :3] @ p_sfm + T_site_sfm[:3, 3]; the COLMAP "
        "model in this folder is already transformed (p_sfm is the mapper's original frame)",
    }
