"""The waypoint pilot over a reconstruction: tracking, wander, 20 Hz, curvature, marks, refusals."""

import numpy as np
import pytest

from virtr.core import path as P
from virtr.core.errors import InputError
from virtr.reconstruct.products import load_recon
from virtr.teach import (
    PilotConfig,
    check_route,
    read_teach_path,
    read_virtual_ruler,
    teach_route,
)

# An L-shaped drive in the open middle of the parking lot (between the rows of cars).
L_ROUTE = np.array([[-30.0, 44.0], [-5.0, 44.0], [-5.0, 30.0]])
STRAIGHT = np.array([[-35.0, 44.0], [15.0, 44.0]])


def test_follows_waypoints_at_20_hz_with_bounded_curvature(teach_site):
    cfg = PilotConfig(wander_sigma_m=0.0, min_turn_radius_m=3.0)
    r = teach_route(teach_site, "el", L_ROUTE, cfg)
    assert r.completed and not r.warnings
    lat = P.signed_lateral_distance(r.planned_xy_m, r.teach_path.xy_m)
    assert np.sqrt(np.mean(lat**2)) < 0.10
    assert np.all(np.diff(r.teach_path.stamps_ns) == 50_000_000)
    assert P.curvature_per_m(r.planned_xy_m)[1:-1].max() <= 1 / 3.0 + 1e-3
    assert r.figures["max_curvature_driven_per_m"] <= 1.3 / 3.0
    # The end is reached and the saved file reads back as recorded.
    assert np.linalg.norm(r.teach_path.xy_m[-1] - L_ROUTE[-1]) < 0.5
    back = read_teach_path(r.files["teach_path"])
    np.testing.assert_allclose(back.T_map_base, r.teach_path.T_map_base, atol=1e-9)
    assert r.files["teach_path"] == teach_site / "routes" / "el" / "teach_path.csv"


def test_wander_has_requested_size(teach_site):
    cfg = PilotConfig(wander_sigma_m=0.04, wander_length_m=8.0, seed=3)
    r = teach_route(teach_site, "wander", STRAIGHT, cfg)
    lat = P.signed_lateral_distance(r.guide_xy_m, r.teach_path.xy_m)
    assert np.std(lat) == pytest.approx(0.04, rel=0.3)
    again = teach_route(teach_site, "wander2", STRAIGHT, cfg)
    np.testing.assert_array_equal(again.teach_path.T_map_base, r.teach_path.T_map_base)


def test_marker_following_virtual_ruler(teach_site):
    s = np.arange(6.0, 46.0, 8.0)
    marks = np.column_stack([STRAIGHT[0, 0] + s, np.full(len(s), 44.0 + 1.3)])
    cfg = PilotConfig(wander_sigma_m=0.0, marker_offset_m=1.0)
    r = teach_route(teach_site, "marks", STRAIGHT, cfg, marks=marks)
    ruler = read_virtual_ruler(r.files["virtual_ruler"])
    assert ruler.commanded_offset_m == 1.0 and not ruler.beyond_end.any()
    np.testing.assert_allclose(ruler.offset_m, 1.0, atol=0.05)
    np.testing.assert_allclose(ruler.arc_length_m, s, atol=0.5)


def test_refuses_route_through_building(teach_site):
    recon = load_recon(teach_site)
    hf = recon.heightfield
    obstacle = (hf.surface_z_m - hf.ground_z_m) > 0.3
    row = int(round((10.0 - hf.origin_xy_m[1]) / hf.resolution_m))
    xs = hf.origin_xy_m[0] + hf.resolution_m * np.arange(hf.shape[1])
    x_wall = xs[(xs <= -30.0) & obstacle[row]].max()  # the first obstacle cell west of x=-30
    expected = -30.0 - (x_wall + hf.resolution_m / 2 + 0.76 + 0.3)
    route = np.array([[-30.0, 10.0], [-60.0, 10.0]])
    issues = check_route(route, hf, recon.coverage).issues
    tight, issue = issues[0], next(i for i in issues if i.blocking)
    assert tight.kind == issue.kind == "clearance" and not tight.blocking
    # Tight where the footprint comes within 0.3 m, blocked once it reaches 0.15 m into it.
    assert tight.start_arc_m == pytest.approx(expected, abs=1.0)
    assert issue.start_arc_m == pytest.approx(expected + 0.3 + 0.15, abs=1.0)
    assert issue.worst < 0 < 0.3 + tight.worst
    with pytest.raises(InputError, match=rf"clearance .* from {issue.start_arc_m:.1f} m"):
        teach_route(teach_site, "wall", route, PilotConfig())
    assert not (teach_site / "routes" / "wall").exists()


def test_refuses_leaving_reconstruction_unless_forced(teach_site):
    route = np.array([[-25.0, -45.0], [-55.0, -45.0]])  # into the hole x, y in [-60, -40]
    with pytest.raises(InputError, match=r"outside the reconstruction from 14\.\d m") as e:
        teach_route(teach_site, "hole", route, PilotConfig())
    assert "14.0 m" in str(e.value) or "13.9 m" in str(e.value)
    assert not (teach_site / "routes" / "hole").exists()
    r = teach_route(teach_site, "hole", route, PilotConfig(), force=True)
    assert r.warnings and all("outside the reconstruction" in w for w in r.warnings)
    assert r.files["teach_path"].is_file()


def test_default_route_out_of_the_box(teach_site):
    """No waypoints: the twin's default route; its markers are measured by the virtual ruler."""
    r = teach_route(teach_site, "default")
    assert r.completed and not r.warnings
    assert r.figures["length_m"] == pytest.approx(P.arc_length(r.waypoints_xy_m), rel=0.02)
    assert r.figures["cross_track_planned_rmse_m"] < 0.05
    assert r.figures["max_curvature_driven_per_m"] <= 1.3 / PilotConfig().min_turn_radius_m
    assert r.ruler is not None and len(r.ruler.marker_id) == 14
    np.testing.assert_allclose(r.ruler.offset_m, 1.0, atol=0.1)  # marks are 1 m left of it
    assert (r.route_dir / "virtual_ruler.csv").is_file()
