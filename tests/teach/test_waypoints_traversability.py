"""Waypoint files (CSV / GeoJSON, ENU / WGS84) and the traversability check on synthetic grids."""

import json

import numpy as np
import pytest

from virtr.core.errors import DataError
from virtr.core.geo import enu_to_geodetic
from virtr.teach import TraversabilityConfig, check_route, read_points, read_waypoints
from virtr.world.model import Heightfield

ORIGIN = (43.66, -79.39, 100.0)
WP = np.array([[0.0, 0.0], [25.5, -3.25], [40.0, 12.0]])


@pytest.fixture()
def site(tmp_path):
    g = {"lat_deg": ORIGIN[0], "lon_deg": ORIGIN[1], "alt_m": ORIGIN[2]}
    (tmp_path / "site.json").write_text(json.dumps({"geo_origin": g}))
    return tmp_path


def _llh():
    return enu_to_geodetic(np.column_stack([WP, np.zeros(3)]), *ORIGIN)


def test_csv_enu_and_latlon(site):
    (site / "a.csv").write_text("# route\nx,y\n" + "".join(f"{x},{y}\n" for x, y in WP))
    np.testing.assert_allclose(read_waypoints(site / "a.csv"), WP, atol=1e-12)
    llh = _llh()
    (site / "b.csv").write_text("lat,lon\n" + "".join(f"{a:.10f},{b:.10f}\n" for a, b, _ in llh))
    np.testing.assert_allclose(read_waypoints(site / "b.csv", site), WP, atol=2e-3)
    (site / "c.csv").write_text("".join(f"{a:.10f} {b:.10f}\n" for a, b, _ in llh))
    np.testing.assert_allclose(read_waypoints(site / "c.csv", site, latlon=True), WP, atol=2e-3)
    (site / "d.csv").write_text("x,y\n1,2\n3,oops\n")
    with pytest.raises(DataError, match="line 3"):
        read_waypoints(site / "d.csv")


def test_geojson_wgs84_enu_and_points(site):
    llh = _llh()
    line = {"type": "Feature", "properties": {},
            "geometry": {"type": "LineString", "coordinates": llh[:, [1, 0]].tolist()}}  # fmt: skip
    (site / "r.geojson").write_text(json.dumps({"type": "FeatureCollection", "features": [line]}))
    np.testing.assert_allclose(read_waypoints(site / "r.geojson", site), WP, atol=2e-3)
    pts = [
        {"type": "Feature", "id": 10 + k, "geometry": {"type": "Point", "coordinates": list(p)}}
        for k, p in enumerate(WP)
    ]
    doc = {"type": "FeatureCollection", "crs": "site-enu", "features": pts}
    (site / "m.geojson").write_text(json.dumps(doc))
    xy, ids = read_points(site / "m.geojson")
    np.testing.assert_allclose(xy, WP, atol=1e-12)
    assert ids.tolist() == [10, 11, 12]
    doc["crs"] = "EPSG:32617"
    (site / "bad.geojson").write_text(json.dumps(doc))
    with pytest.raises(DataError, match="not supported"):
        read_points(site / "bad.geojson")


def _grid(ground: np.ndarray, surface: np.ndarray | None = None, res: float = 0.25):
    return Heightfield(np.array([-5.0, -10.0]), res, ground, ground if surface is None else surface)


def test_slope_on_synthetic_ramp():
    """Flat, then a 30 deg ramp from x = 20 m to 24 m, then a 10 deg one from 34 m."""
    x = -5.0 + 0.25 * np.arange(241)
    z = np.interp(x, [20.0, 24.0], [0.0, 4.0 * np.tan(np.radians(30))])
    z = z + np.clip(x - 34.0, 0, None) * np.tan(np.radians(10))
    hf = _grid(np.tile(z, (81, 1)))
    rep = check_route(np.array([[0.0, 0.0], [50.0, 0.0]]), hf, None)
    assert [i.kind for i in rep.issues] == ["slope"]
    (issue,) = rep.issues
    assert issue.start_arc_m == pytest.approx(20.0, abs=1.0)
    assert issue.end_arc_m == pytest.approx(24.0, abs=1.0)
    assert issue.worst == pytest.approx(30.0, abs=1.0)
    loose = check_route(np.array([[0.0, 0.0], [50.0, 0.0]]), hf, None,
                        TraversabilityConfig(max_slope_deg=35.0))  # fmt: skip
    assert loose.ok
    assert np.all(np.abs(rep.slope_deg[rep.arc_m > 36.0] - 10.0) < 0.5)


def test_clearance_and_coverage_on_synthetic_grid():
    g = np.zeros((81, 241))
    s = g.copy()
    s[44:, 100:104] = 1.0  # a 1 m thick wall at x in [20, 20.75], y >= 1 m
    cov = np.ones_like(g, dtype=bool)
    cov[:, 200:] = False  # nothing reconstructed at x >= 45 m
    cov[40, 60] = False  # a one-cell hole is closed, not reported
    hf = _grid(g, s)
    rep = check_route(np.array([[0.0, 0.0], [50.0, 0.0]]), hf, cov)
    kinds = [i.kind for i in rep.issues]
    assert kinds == ["clearance", "coverage"]
    # Wall edge 0.875 m from the robot's centre line (cell edge y = 1 - 0.125); footprint
    # half-width 0.69 -> clearance 0.185 m along the wall (corner effects within a cell).
    assert rep.issues[0].worst == pytest.approx(0.185, abs=0.13)
    assert rep.issues[1].start_arc_m == pytest.approx(45.0 - 0.125 - 0.76, abs=1.0)
    # A tight clearance is reported but does not block; leaving the reconstruction does.
    assert not rep.issues[0].blocking and rep.issues[1].blocking
    assert not rep.drivable
    tight = check_route(np.array([[0.0, 0.0], [40.0, 0.0]]), hf, cov)
    assert not tight.ok and tight.drivable
    assert tight.blocking_messages() == []
    hit = check_route(np.array([[0.0, 1.2], [40.0, 1.2]]), hf, cov)
    assert not hit.drivable and hit.issues[0].worst < 0
    assert "(tight)" not in hit.blocking_messages()[0]
    assert "(tight)" in tight.messages()[0]


def test_crossing_a_thin_fence_blocks():
    g = np.zeros((81, 241))
    s = g.copy()
    s[:, 120] = 1.2  # a one-cell (0.25 m) fence across the route at x = 25 m
    rep = check_route(np.array([[0.0, 0.0], [50.0, 0.0]]), _grid(g, s), None)
    assert not rep.drivable
    block = [i for i in rep.issues if i.blocking]
    assert block[0].start_arc_m == pytest.approx(25.0 - 0.76 + 0.15, abs=0.5)
