"""A forecast on disk: ``forecast.json``, ``forecast.geojson`` (WGS84) and ``forecast.png``.

:func:`write_forecast` writes the three into one folder atomically (the folder is replaced
as a whole); :func:`forecast_to_dict` / :func:`forecast_from_dict` round-trip the JSON;
:func:`forecast_geojson` is an RFC 7946 FeatureCollection with one LineString per stretch
(``[lon, lat, alt]``: degrees WGS84, metres above the ellipsoid) carrying its quality;
:func:`plot_forecast` draws the stretches coloured by quality over the orthophoto
(matplotlib, Agg, no window).
"""

from __future__ import annotations

import io
import json
import math
import os
from pathlib import Path
from typing import Any

import numpy as np

from virtr.core.errors import DataError
from virtr.forecast.localizability import SampleForecast, Stretch
from virtr.forecast.site import FORECAST_FORMAT, Forecast

COLORS = {"good": "#1a9850", "weak": "#d73027"}
"""Line colour of a stretch by quality (green good, red weak)."""


def _num(x: float) -> float | None:
    """JSON has no inf/nan: None for them."""
    return float(x) if math.isfinite(x) else None


def _stretch_dict(s: Stretch) -> dict[str, Any]:
    return {
        "index": s.index, "start_m": s.start_m, "end_m": s.end_m, "quality": s.quality,
        "reasons": list(s.reasons), "num_samples": s.num_samples, "num_weak": s.num_weak,
        "min_eigenvalue": _num(s.min_eigenvalue), "min_matched_ratio": _num(s.min_matched_ratio),
        "max_lateral_sigma_m": _num(s.max_lateral_sigma_m),
        "xy_m": np.round(s.xy_m, 3).tolist(), "z_m": np.round(s.z_m, 3).tolist(),
    }  # fmt: skip


def _stretch_from(d: dict[str, Any]) -> Stretch:
    nan = float("nan")
    return Stretch(
        int(d["index"]), float(d["start_m"]), float(d["end_m"]), str(d["quality"]),
        tuple(d.get("reasons", ())), int(d["num_samples"]), int(d["num_weak"]),
        nan if d.get("min_eigenvalue") is None else float(d["min_eigenvalue"]),
        nan if d.get("min_matched_ratio") is None else float(d["min_matched_ratio"]),
        math.inf if d.get("max_lateral_sigma_m") is None else float(d["max_lateral_sigma_m"]),
        np.asarray(d["xy_m"], np.float64).reshape(-1, 2), np.asarray(d["z_m"], np.float64),
    )  # fmt: skip


def _samples_dict(s: SampleForecast) -> dict[str, Any]:
    def col(a: np.ndarray) -> list:
        return [_num(float(x)) for x in np.asarray(a, float).ravel()]

    return {
        "vertex_index": s.vertex_index.tolist(), "arc_length_m": col(s.arc_length_m),
        "xy_m": np.round(s.xy_m, 3).tolist(),
        "hessian_eigenvalues": [col(r) for r in s.hessian_eigenvalues],
        "matched_ratio": col(s.matched_ratio), "converged": s.converged.tolist(),
        "return_error_m": col(s.return_error_m), "lateral_sigma_m": col(s.lateral_sigma_m),
        "num_points": s.num_points.tolist(), "weak": s.weak.tolist(),
        "reasons": [list(r) for r in s.reasons],
    }  # fmt: skip


def _samples_from(d: dict[str, Any]) -> SampleForecast:
    def arr(key: str, none: float = float("nan")) -> np.ndarray:
        return np.array([none if x is None else x for x in d[key]], dtype=np.float64)

    eig = np.array([[np.nan if x is None else x for x in r] for r in d["hessian_eigenvalues"]],
                   dtype=np.float64).reshape(-1, 6)  # fmt: skip
    return SampleForecast(
        np.asarray(d["vertex_index"], np.int64), arr("arc_length_m"),
        np.asarray(d["xy_m"], np.float64).reshape(-1, 2), eig, arr("matched_ratio"),
        np.asarray(d["converged"], bool), arr("return_error_m", math.inf),
        arr("lateral_sigma_m", math.inf), np.asarray(d["num_points"], np.int64),
        np.asarray(d["weak"], bool), tuple(tuple(r) for r in d["reasons"]),
    )  # fmt: skip


def forecast_to_dict(f: Forecast) -> dict[str, Any]:
    """The JSON-ready form of a forecast (no inf/nan: None)."""
    return {
        "format": FORECAST_FORMAT,
        "site": f.site,
        "route": f.route,
        "route_length_m": f.route_length_m,
        "weak_share": f.weak_share,
        "num_stretches": len(f.stretches),
        "num_weak_stretches": len(f.weak_stretches()),
        "weak_stretches_m": [[s.start_m, s.end_m] for s in f.weak_stretches()],
        "mesh_source": f.mesh_source,
        "cloud_sha256": f.cloud_sha256,
        "geo_origin": None if f.geo_origin is None else list(f.geo_origin),
        "seconds": f.seconds,
        "config": f.config,
        "stretches": [_stretch_dict(s) for s in f.stretches],
        "samples": None if f.samples is None else _samples_dict(f.samples),
    }


def forecast_from_dict(d: dict[str, Any]) -> Forecast:
    """Inverse of :func:`forecast_to_dict`.

    Raises:
        DataError: not a virtr forecast.
    """
    if not isinstance(d, dict) or d.get("format") != FORECAST_FORMAT:
        raise DataError(f"not a virtr forecast ({FORECAST_FORMAT}); re-run `virtr forecast`")
    try:
        return Forecast(
            site=str(d["site"]), route=str(d["route"]),
            route_length_m=float(d["route_length_m"]),
            stretches=tuple(_stretch_from(s) for s in d["stretches"]),
            samples=None if d.get("samples") is None else _samples_from(d["samples"]),
            mesh_source=str(d.get("mesh_source", "")), cloud_sha256=str(d.get("cloud_sha256", "")),
            config=dict(d.get("config") or {}), seconds=float(d.get("seconds", 0.0)),
            geo_origin=None if d.get("geo_origin") is None else tuple(d["geo_origin"]),
        )  # fmt: skip
    except (KeyError, TypeError, ValueError) as exc:
        raise DataError(f"the forecast is incomplete ({exc!r}); re-run `virtr forecast`") from None


def forecast_geojson(f: Forecast) -> dict[str, Any]:
    """One LineString Feature per stretch, in WGS84 (needs the forecast's geo origin).

    Raises:
        DataError: the site has no geo origin (site.json).
    """
    from virtr.core.geo import enu_to_geodetic

    if f.geo_origin is None:
        raise DataError(f"site {f.site!r} has no geo origin (site.json); GeoJSON needs one")
    feats = []
    for s in f.stretches:
        xyz = np.column_stack([s.xy_m, s.z_m])
        llh = enu_to_geodetic(xyz, *f.geo_origin) if len(xyz) else np.zeros((0, 3))
        props = {k: v for k, v in _stretch_dict(s).items() if k not in ("xy_m", "z_m")}
        props["stroke"] = COLORS[s.quality]
        feats.append({
            "type": "Feature",
            "geometry": {"type": "LineString",
                         "coordinates": [[float(lo), float(la), float(al)] for la, lo, al in llh]},
            "properties": props,
        })  # fmt: skip
    return {
        "type": "FeatureCollection",
        "properties": {
            "site": f.site, "route": f.route, "route_length_m": f.route_length_m,
            "weak_share": f.weak_share, "geo_origin_lat_lon_alt": list(f.geo_origin),
            "altitude": "metres above the WGS84 ellipsoid",
        },
        "features": feats,
    }  # fmt: skip


def stretches_from_geojson(
    gj: dict[str, Any], geo_origin: tuple[float, float, float]
) -> list[tuple[str, np.ndarray]]:
    """(quality, (K, 3) map-frame xyz) per stretch of a :func:`forecast_geojson` collection."""
    from virtr.core.geo import geodetic_to_enu

    out = []
    for ft in gj["features"]:
        c = np.asarray(ft["geometry"]["coordinates"], np.float64).reshape(-1, 3)
        enu = geodetic_to_enu(c[:, [1, 0, 2]], *geo_origin) if len(c) else np.zeros((0, 3))
        out.append((str(ft["properties"]["quality"]), enu))
    return out


def plot_forecast(
    f: Forecast, ortho: Any = None, path: str | os.PathLike[str] | None = None
) -> bytes:
    """PNG bytes: the stretches coloured by quality over the orthophoto (if given).

    Args:
        f: the forecast. ortho: a :class:`virtr.io.orthophoto.Orthophoto` or None.
        path: also write the PNG here (atomically).
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.lines import Line2D

    fig = Figure(figsize=(7.0, 6.0), dpi=120, layout="constrained")
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    if ortho is not None:
        H, W = ortho.rgba.shape[:2]
        r = ortho.res_m
        ext = (ortho.x0_m - r / 2, ortho.x0_m + (W - 0.5) * r,
               ortho.y_top_m - (H - 0.5) * r, ortho.y_top_m + r / 2)  # fmt: skip
        ax.imshow(ortho.rgba, extent=ext, origin="upper", interpolation="bilinear")
    for s in f.stretches:
        if len(s.xy_m):
            ax.plot(s.xy_m[:, 0], s.xy_m[:, 1], color=COLORS[s.quality], lw=3.0,
                    solid_capstyle="butt")  # fmt: skip
    xy = np.concatenate([s.xy_m for s in f.stretches if len(s.xy_m)] or [np.zeros((1, 2))])
    pad = 10.0
    ax.set_xlim(xy[:, 0].min() - pad, xy[:, 0].max() + pad)
    ax.set_ylim(xy[:, 1].min() - pad, xy[:, 1].max() + pad)
    ax.set_aspect("equal")
    ax.set_xlabel("x (east), m")
    ax.set_ylabel("y (north), m")
    n_w = len(f.weak_stretches())
    ax.set_title(f"{f.site} / {f.route}: localizability forecast, {n_w} of {len(f.stretches)} "
                 f"stretches weak ({f.weak_share * 100:.0f} % of {f.route_length_m:.0f} m)",
                 fontsize=9)  # fmt: skip
    ax.legend(handles=[Line2D([], [], color=COLORS["good"], lw=3, label="good"),
                       Line2D([], [], color=COLORS["weak"], lw=3,
                              label="weak (odometry only)")], loc="best", fontsize=8)  # fmt: skip
    buf = io.BytesIO()
    fig.savefig(buf, format="png", metadata={"Software": None})
    data = buf.getvalue()
    if path is not None:
        from virtr.io.atomic import atomic_open

        with atomic_open(path, "wb") as fh:
            fh.write(data)
    return data


def forecast_dir(site_dir: str | os.PathLike[str], route: str) -> Path:
    """``SITE/routes/NAME/forecast``, the default output folder."""
    from virtr.forecast.site import FORECAST_DIR
    from virtr.graph.routes import route_dir

    return route_dir(site_dir, route) / FORECAST_DIR


def write_forecast(
    f: Forecast, out_dir: str | os.PathLike[str], site_dir: str | os.PathLike[str] | None = None
) -> Path:
    """Write forecast.json, forecast.geojson (when the site has a geo origin) and forecast.png
    (over ``SITE/recon/orthophoto.png`` when ``site_dir`` has one) into ``out_dir``, replacing
    the folder atomically; returns it."""
    from virtr.io.atomic import atomic_dir, write_json
    from virtr.io.orthophoto import load_orthophoto

    ortho = None if site_dir is None else load_orthophoto(Path(site_dir) / "recon")
    out = Path(out_dir)
    with atomic_dir(out) as tmp:
        write_json(tmp / "forecast.json", forecast_to_dict(f))
        if f.geo_origin is not None:
            write_json(tmp / "forecast.geojson", forecast_geojson(f))
        plot_forecast(f, ortho, tmp / "forecast.png")
    return out


def load_forecast(path: str | os.PathLike[str]) -> Forecast:
    """Read a forecast.json (or the folder holding one).

    Raises:
        DataError: missing or unreadable (the message says to run ``virtr forecast``).
    """
    p = Path(path)
    p = p / "forecast.json" if p.is_dir() else p
    try:
        return forecast_from_dict(json.loads(p.read_text()))
    except (OSError, json.JSONDecodeError) as exc:
        raise DataError(f"cannot read the forecast {p} ({exc}); run `virtr forecast`") from None


def forecast_status(site_dir: str | os.PathLike[str], route: str) -> dict[str, Any] | str:
    """The route's forecast in brief (``virtr route show``), or ``"not run"``.

    Returns:
        ``weak_share`` (0..1 of the route's length), ``weak_stretches`` and ``stretches``
        (counts), ``weak_stretches_m`` ([start, end] m), ``stale`` (the reconstruction changed
        since: re-run it), ``path``; or ``"not run"`` when there is none (or it is unreadable).
    """
    d = forecast_dir(site_dir, route)
    if not (d / "forecast.json").is_file():
        return "not run"
    try:
        f = load_forecast(d)
    except DataError:
        return "not run"
    sha = ""
    recon_json = Path(site_dir) / "recon" / "recon.json"
    if recon_json.is_file():
        try:
            sha = json.loads(recon_json.read_text()).get("sha256", {}).get("cloud.ply", "")
        except (OSError, json.JSONDecodeError):
            sha = ""
    weak = f.weak_stretches()
    return {
        "weak_share": round(f.weak_share, 4),
        "weak_stretches": len(weak),
        "stretches": len(f.stretches),
        "weak_stretches_m": [[s.start_m, s.end_m] for s in weak],
        "stale": bool(sha) and sha != f.cloud_sha256,
        "path": str(d),
    }


def site_forecast_overlay(site_dir: str | os.PathLike[str]) -> dict[str, Any]:
    """The weak stretches of every route of the site that has a forecast, for the teach page.

    Returns:
        ``{"routes": {name: {"weak_share", "stretches", "stale", "weak": [{"start_m",
        "end_m", "reasons", "xy_m"}, ...]}}}`` (map frame, metres; xy rounded to 1 cm).
    """
    from virtr.graph.routes import list_routes

    out: dict[str, Any] = {}
    for name in list_routes(site_dir):
        st = forecast_status(site_dir, name)
        if not isinstance(st, dict):
            continue
        f = load_forecast(forecast_dir(site_dir, name))
        out[name] = {
            "weak_share": st["weak_share"],
            "stretches": st["stretches"],
            "stale": st["stale"],
            "weak": [{"start_m": s.start_m, "end_m": s.end_m, "reasons": list(s.reasons),
                      "xy_m": np.round(s.xy_m, 2).tolist()} for s in f.weak_stretches()],
        }  # fmt: skip
    return {"routes": out}
