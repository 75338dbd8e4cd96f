"""Measure a reconstruction's errors against the twin's truth as ``model`` backend parameters.

Issue 12 item 5: the ``model`` backend's error parameters (``ModelBackendConfig``) should come
from measured reconstructions, not guesses. Given a site with ``SITE/truth`` (world + survey
cameras) and ``SITE/recon`` (any backend), this script fits, against the true mesh:

1. closest true-surface point ``q``, its triangle normal ``n`` and label for each cloud point
   ``p`` (Open3D ``RaycastingScene.compute_closest_points``), signed distance
   ``s = (p - q) . n``;
2. scale (3) and drift (4) first on the points within 1.5 m, then ``floater_fraction``: the
   share of points farther than ``--floater-m`` (default 0.3 m) from the scale + drift
   surface (so a drifted map is not counted as floaters), relative to the rest, with their
   offsets' 10th / 90th percentiles; scale and drift are refitted without the floaters;
3. ``scale_error``: least squares of ``s = scale_error * ((q - c) . n) + r`` over the
   non-floaters, ``c`` the scene centre (the model backend scales about it): walls measure the
   horizontal scale, roofs and ground the vertical; reported per direction too;
4. drift: medians of the residual ``r`` in ``--tile-m`` (5 m) xy tiles of one surface class
   (``--drift-class``, default road: the paved surfaces; textureless ground errs in its own
   way, reported as per-class tile offsets and its noise), or of all surfaces; the model's
   drift is a sum of ``drift_num_waves`` = 3 sinusoids of amplitude U(0.5, 1) A / 3 per axis,
   whose standard deviation is 0.312 A, so ``drift_amplitude_m = std(tile medians) / 0.312``
   (the same on walls: the horizontal drift); ``drift_wavelength_m`` from the first zero
   crossing of the tile field's radial autocorrelation, which for plane waves of random
   direction is ``J0(2 pi d / lambda)``, zero at ``d = 0.383 lambda`` (a rough figure);
5. ``noise_sigma_m``: robust standard deviation (1.4826 MAD) of ``r`` minus its tile median,
   overall and per surface class (truth label);
6. ``hole_fraction``: share of the truth surface the survey saw (``min_views`` = 2 cameras,
   ``virtr.reconstruct.surface``) with no kept cloud point projecting (onto the truth) within
   0.2 m, overall, per class and within ``--corridor-m`` of the default route;
   ``hole_radius_m``: the area-weighted mean equivalent radius of the connected missing
   regions (0.5 m xy cells).

``--align offset`` first removes the SfM cameras' mean offset from the true ones (e.g. a
barometric altitude offset), ``--align sim3`` their Sim(3) (offset and scale reported apart).

It prints the figures and writes them (with the site, backend and the survey's realism) to
``--out`` JSON, ready to become a named preset that cites this run.

``--validate`` first builds a ``model`` backend reconstruction of the parking world with
known parameters and checks that the fit recovers them (the fit's own accuracy).

Run: ``python benchmarks/fit_recon_error_model.py --site SITE [--out fit.json]``
or   ``python benchmarks/fit_recon_error_model.py --validate``
"""

from __future__ import annotations

import argparse
import contextlib
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

DRIFT_STD_PER_AMPLITUDE = 0.312
"""std of 3 sinusoids of amplitude U(0.5, 1) A / 3 over A: sqrt(3 * (7 / 108) / 2)."""


def fit(
    site: Path,
    floater_m: float = 0.3,
    tile_m: float = 5.0,
    seed: int = 0,
    align: str = "none",
    corridor_m: float = 30.0,
    drift_class: str | None = "road",
) -> dict:
    """The error-model parameters measured on SITE/recon against SITE/truth (see module).

    ``align``: "none" fits the map as delivered; "offset" first removes the mean offset of the
    SfM camera centres (SITE/sfm) from the true ones (a barometric altitude offset, which the
    model backend does not model: the self-check flags it), keeping the georegistration's
    scale in the fit; "sim3" removes the Sim(3) that fits the camera centres onto the true
    ones (offset and scale reported apart in ``alignment``, not fitted).
    ``corridor_m``: holes are also measured within this distance of the world's default
    route (the submap radius: what the robot's localization sees).
    ``drift_class``: the smooth drift is measured on this surface class's tiles (the paved
    surfaces: textureless ground errs in its own way, measured as its noise), when it has at
    least 20 tiles; None: on all surfaces. Per-class tile offsets are reported too."""
    import open3d as o3d
    from scipy import ndimage
    from scipy.spatial import cKDTree

    from virtr.core.labels import SemanticLabel
    from virtr.reconstruct.products import load_recon
    from virtr.reconstruct.surface import visible_surface
    from virtr.world.store import load_world

    world = load_world(site)
    loaded = load_recon(site, verify=False)
    p = np.asarray(loaded.recon.points_m, np.float64)
    alignment = None
    if align not in ("none", "offset", "sim3"):
        raise ValueError(f"align must be none, offset or sim3, got {align!r}")
    if align != "none":
        from bench_realistic_survey import scale_figures
        from virtr.core.sim3 import apply_similarity, decompose_similarity

        f = scale_figures(site)
        alignment = {
            "mode": align,
            "camera_offset_truth_minus_map_m": np.asarray(f["offset_m"]).tolist(),
            "map_horizontal_scale": f["map_horizontal_scale"],
            "map_vertical_scale": f["map_vertical_scale"],
            "map_ground_depth_ratio": f["map_ground_depth_ratio"],
        }
        if align == "offset":
            p = p + np.asarray(f["offset_m"])
        else:
            p = apply_similarity(f["S_truth_sfm"], p)
            sc, _, t = decompose_similarity(f["S_truth_sfm"])
            alignment.update(scale=sc, translation_m=t.tolist(), camera_rms_m=f["sim3_rms_m"])
    rng = np.random.default_rng(seed)
    if len(p) > 2_000_000:
        p = p[rng.choice(len(p), 2_000_000, replace=False)]
    m = world.mesh
    off = (m.vertices_m.min(axis=0) + m.vertices_m.max(axis=0)) / 2
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.core.Tensor((m.vertices_m - off).astype(np.float32)),
                        o3d.core.Tensor(np.asarray(m.triangles, np.uint32)))  # fmt: skip
    ans = scene.compute_closest_points(o3d.core.Tensor((p - off).astype(np.float32)))
    q = ans["points"].numpy().astype(np.float64) + off
    tri = ans["primitive_ids"].numpy().astype(np.int64)
    v = m.vertices_m[m.triangles[tri]]
    n = np.cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0])
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)
    labels = m.triangle_labels[tri]
    d = np.linalg.norm(p - q, axis=1)
    s = np.einsum("ij,ij->i", p - q, n)
    c = np.array([*world.extent_xy_m[:2] / 2 + world.extent_xy_m[2:] / 2, 0.0])
    c[2] = float(np.median(q[:, 2]))
    lever = np.einsum("ij,ij->i", q - c, n)
    horiz = np.abs(n[:, 2]) < 0.5
    ij = np.floor(q[:, :2] / tile_m).astype(np.int64)
    ij -= ij.min(axis=0)
    key = ij[:, 0] * 100_000 + ij[:, 1]

    def scale_fit(mask: np.ndarray, keep: np.ndarray) -> float:
        x, y = lever[mask & keep], s[mask & keep]
        return (
            float(np.sum(x * y) / np.sum(x * x))
            if len(x) > 100 and np.sum(x * x) > 0
            else float("nan")
        )

    def mad(x: np.ndarray) -> float:
        """Robust standard deviation (1.4826 median absolute deviation); NaN when empty."""
        return float(1.4826 * np.median(np.abs(x - np.median(x)))) if len(x) else float("nan")

    def tiles(r: np.ndarray, keep: np.ndarray):
        """Tile keys, per-point tile index (of the kept points), counts and medians of r."""
        keys, inv = np.unique(key[keep], return_inverse=True)
        cnt = np.bincount(inv)
        by_tile = np.split(r[keep][np.argsort(inv, kind="stable")], np.cumsum(cnt)[:-1])
        return keys, inv, cnt, np.array([np.median(a) for a in by_tile])

    # 1. a generous cut, the scale and the drift; 2. floaters against scale + drift (so the
    # drift is not counted as floaters); 3. scale and drift again without the floaters
    ok = d <= max(1.5, 3 * floater_m)
    for _ in range(2):
        scale = scale_fit(np.ones(len(p), bool), ok)
        r = s - (scale if np.isfinite(scale) else 0.0) * lever
        keys, inv, cnt, med = tiles(r, ok)
        tile_of = dict(zip(keys.tolist(), med.tolist(), strict=True))
        fallback = float(np.median(med))
        base = np.array([tile_of.get(k, fallback) for k in key.tolist()])
        floater = np.abs(r - base) > floater_m
        ok = ~floater
    keys, inv, cnt, med = tiles(r, ok)
    tile_offsets = {}
    for k in np.unique(labels[ok]):
        _, _, c_cnt, c_med = tiles(r, ok & (labels == k))
        if np.sum(c_cnt >= 20) >= 5:
            cm = c_med[c_cnt >= 20]
            tile_offsets[SemanticLabel(int(k)).name.lower()] = {
                "median_m": float(np.median(cm)), "std_m": float(np.std(cm)),
                "robust_std_m": mad(cm)}  # fmt: skip
    dmask = ok
    if drift_class is not None:
        cls = ok & (labels == int(SemanticLabel[drift_class.upper()]))
        if np.sum(tiles(r, cls)[2] >= 20) >= 20:
            dmask = cls
    dkeys, _, dcnt, dmed = tiles(r, dmask)
    good = dcnt >= 20
    tile_xy = np.column_stack([dkeys // 100_000, dkeys % 100_000])[good] * tile_m
    field = dmed[good] - np.median(dmed[good])
    amp = float(np.std(field) / DRIFT_STD_PER_AMPLITUDE)
    # the same within corridor_m of the default route (what the robot's submaps hold)
    route = np.asarray(world.default_route_xy_m, float).reshape(-1, 2)
    qmin = np.floor(q[:, :2] / tile_m).min(axis=0) * tile_m
    centre_xy = tile_xy + qmin + tile_m / 2
    near = (
        cKDTree(route).query(centre_xy)[0] <= corridor_m
        if len(route)
        else np.ones(len(field), bool)
    )
    amp_route = float(np.std(field[near] - np.median(field[near])) / DRIFT_STD_PER_AMPLITUDE)
    # horizontal drift: the same tile medians on walls only (their normals are horizontal)
    wk, _, wcnt, wmed = tiles(r, ok & horiz)
    wfield = wmed[wcnt >= 20]
    amp_h = (
        float(np.std(wfield - np.median(wfield)) / DRIFT_STD_PER_AMPLITUDE)
        if len(wfield) >= 5
        else float("nan")
    )
    # radial autocorrelation of the tile field
    tree = cKDTree(tile_xy)
    lags = np.arange(1, 16) * tile_m
    ac = []
    for lag in lags:
        pairs = tree.query_pairs(lag + tile_m / 2, output_type="ndarray")
        dist = np.linalg.norm(tile_xy[pairs[:, 0]] - tile_xy[pairs[:, 1]], axis=1)
        sel = pairs[np.abs(dist - lag) <= tile_m / 2]
        ac.append(float(np.mean(field[sel[:, 0]] * field[sel[:, 1]]) / np.var(field))
                  if len(sel) > 10 else np.nan)  # fmt: skip
    ac = np.array(ac)
    below = np.where(ac < 0)[0]
    wavelength = float("nan")
    if len(below) and below[0] > 0:  # J0(2 pi d / lambda) crosses zero at d = 0.383 lambda
        k = below[0]
        zero = lags[k - 1] + tile_m * ac[k - 1] / (ac[k - 1] - ac[k])
        wavelength = float(zero / 0.383)
    # noise: residual minus its tile's median
    resid = r[ok] - med[inv]
    off_float = np.abs(r - base)[floater]

    lab_ok = labels[ok]
    per_class = {
        SemanticLabel(int(k)).name.lower(): {"noise_sigma_m": mad(resid[lab_ok == k]),
                                            "points": int(np.sum(lab_ok == k))}
        for k in np.unique(lab_ok)
    }  # fmt: skip
    # holes: visible truth samples without a cloud point within 0.2 m (overall, per class and
    # within corridor_m of the default route)
    vis = visible_surface(world, site, 0.25, np.random.default_rng(seed))
    sp = vis.samples.points_m[vis.visible]
    sp_lab = m.triangle_labels[vis.samples.triangle_ids[vis.visible]]
    # covered: a kept cloud point projects (onto the truth) within 0.2 m of the sample; the
    # projection q, not p, so that the drift and the noise are not counted as holes
    dist, _ = cKDTree(q[ok]).query(sp, distance_upper_bound=0.2)
    missing = ~np.isfinite(dist)
    near_route = cKDTree(route).query(sp[:, :2])[0] <= corridor_m if len(route) else missing
    holes_by_class = {
        SemanticLabel(int(k)).name.lower(): round(float(missing[sp_lab == k].mean()), 4)
        for k in np.unique(sp_lab)
    }

    def hole_radius(miss: np.ndarray, where: np.ndarray) -> float:
        """Area-weighted mean equivalent radius of the connected missing 0.5 m xy cells."""
        cell = 0.5
        gij = np.floor((sp[:, :2] - sp[:, :2].min(axis=0)) / cell).astype(np.int64)
        grid = np.zeros(gij.max(axis=0) + 1, bool)
        sel = miss & where
        grid[gij[sel, 0], gij[sel, 1]] = True
        lab, nlab = ndimage.label(grid)
        areas = np.bincount(lab.ravel())[1:] * cell * cell
        return float(np.sum(np.sqrt(areas / np.pi) * areas) / np.sum(areas)) if nlab else 0.0

    radius = hole_radius(missing, np.ones(len(sp), bool))
    radius_route = hole_radius(missing, near_route)
    summary: dict = {}
    with contextlib.suppress(OSError, ValueError):
        summary = json.loads((site / "images" / "survey_summary.json").read_text())
    return {
        "site": str(site),
        "backend": loaded.meta.get("backend"),
        "survey_realism": summary.get("realism"),
        "alignment": alignment,
        "points": int(len(p)),
        "floater_fraction": float(floater.sum() / max(ok.sum(), 1)),
        "floater_offset_p10_p90_m": [float(np.percentile(off_float, q)) for q in (10, 90)]
        if len(off_float)
        else None,
        "scale_error": scale,
        "scale_error_horizontal": scale_fit(horiz, ok),
        "scale_error_vertical": scale_fit(~horiz, ok),
        "drift_amplitude_m": amp,
        "drift_wavelength_m": wavelength,
        "drift_amplitude_horizontal_m": amp_h,
        "drift_amplitude_near_route_m": amp_route,
        "drift_measured_on": drift_class if dmask is not ok else "all surfaces",
        "tile_offsets_by_class": tile_offsets,
        "drift_autocorrelation": {
            f"{lag:.0f} m": round(float(a), 3) for lag, a in zip(lags, ac, strict=True)
        },
        "noise_sigma_m": mad(resid),
        "noise_by_class": per_class,
        "hole_fraction": float(missing.mean()),
        "hole_radius_m": radius,
        "hole_fraction_by_class": holes_by_class,
        "hole_fraction_near_route": float(missing[near_route].mean()),
        "hole_radius_near_route_m": radius_route,
        "corridor_m": corridor_m,
        "accuracy_median_m": float(np.median(d)),
        "accuracy_p90_m": float(np.percentile(d, 90)),
    }


def validate(tmp: Path) -> None:
    """Fit a model-backend reconstruction made with known parameters; print set vs found."""
    from virtr.reconstruct.model_backend import ModelBackendConfig, run_model_backend
    from virtr.world.presets import build_world
    from virtr.world.store import save_world

    site = tmp / "model_site"
    save_world(build_world("parking", 0), site)
    cfg = ModelBackendConfig(noise_sigma_m=0.03, drift_amplitude_m=0.10, drift_wavelength_m=50.0,
                             scale_error=0.004, hole_fraction=0.05, hole_radius_m=1.5,
                             floater_fraction=0.01, point_spacing_m=0.15)  # fmt: skip
    t0 = time.perf_counter()
    run_model_backend(site, cfg, seed=3)
    t1 = time.perf_counter()
    got = fit(site)
    print(f"validation (model backend {t1 - t0:.0f} s, fit {time.perf_counter() - t1:.0f} s):")
    for k in ("noise_sigma_m", "drift_amplitude_m", "drift_wavelength_m", "scale_error",
              "hole_fraction", "hole_radius_m", "floater_fraction"):  # fmt: skip
        print(f"  {k}: set {getattr(cfg, k)}, found {got[k]:.4g}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--site", type=Path, default=None)
    ap.add_argument("--out", type=Path, default=None, help="write the figures as JSON")
    ap.add_argument("--floater-m", type=float, default=0.3)
    ap.add_argument("--tile-m", type=float, default=5.0)
    ap.add_argument("--validate", action="store_true")
    ap.add_argument("--align", choices=("none", "offset", "sim3"), default="none",
                    help="remove the SfM cameras' mean offset (offset) or their Sim(3) (sim3) "
                    "from the truth before the fit")  # fmt: skip
    ap.add_argument("--align-cameras", action="store_true", help="same as --align sim3")
    ap.add_argument("--drift-class", default="road",
                    help="surface class whose tiles measure the drift, or 'all'")  # fmt: skip
    ap.add_argument("--corridor-m", type=float, default=30.0,
                    help="holes also within this distance of the default route, m")  # fmt: skip
    args = ap.parse_args()
    if args.validate:
        with tempfile.TemporaryDirectory() as tmp:
            validate(Path(tmp))
    if args.site is not None:
        t0 = time.perf_counter()
        align = "sim3" if args.align_cameras else args.align
        got = fit(args.site, args.floater_m, args.tile_m, align=align, corridor_m=args.corridor_m,
                  drift_class=None if args.drift_class == "all" else args.drift_class)  # fmt: skip
        print(json.dumps(got, indent=1, default=float))
        print(f"fit {time.perf_counter() - t0:.0f} s")
        if args.out:
            args.out.write_text(json.dumps(got, indent=1, default=float))


if __name__ == "__main__":
    main()
