"""The displacement field: bilinear nodes, its inverse, heading, differences, file form."""

from __future__ import annotations

import numpy as np
import pytest

from virtr.core.errors import DataError, InputError
from virtr.correct.field import DisplacementField, FieldGrid


def _field(fn, spacing_m: float = 5.0) -> DisplacementField:
    """A field whose nodes hold ``fn`` (P, 2) -> (P, 3) over a 60 x 40 m area."""
    grid = FieldGrid.covering(np.array([[-30.0, -20.0], [30.0, 20.0]]), spacing_m)
    return DisplacementField(grid, fn(grid.node_xy_m()))


def _affine(xy: np.ndarray) -> np.ndarray:
    A = np.array([[0.02, -0.01], [0.005, -0.015]])
    return np.column_stack([xy @ A.T + [0.3, -0.2], 0.001 * xy[:, 0] + 0.05])


def test_an_affine_field_is_reproduced_exactly_between_nodes() -> None:
    f = _field(_affine)
    p = np.random.default_rng(0).uniform([-29, -19, -2], [29, 19, 5], (500, 3))
    np.testing.assert_allclose(f.displacement(p), _affine(p[:, :2]), atol=1e-12)
    np.testing.assert_allclose(f.apply(p), p + _affine(p[:, :2]), atol=1e-12)
    # the Jacobian of the horizontal displacement is the affine map's
    J = f.jacobian_xy(p)
    np.testing.assert_allclose(J, np.broadcast_to([[0.02, -0.01], [0.005, -0.015]], J.shape))


def test_inverse_takes_reconstruction_points_back() -> None:
    def bent(xy: np.ndarray) -> np.ndarray:
        w = 2 * np.pi / 50.0
        return np.column_stack(
            [0.3 * np.sin(w * xy[:, 1]), 0.25 * np.cos(w * xy[:, 0]), 0.1 * np.sin(w * xy[:, 0])]
        )

    f = _field(bent)
    p = np.random.default_rng(1).uniform([-25, -15, 0], [25, 15, 3], (300, 3))
    np.testing.assert_allclose(f.inverse(f.apply(p)), p, atol=1e-8)


def test_heading_offset_undoes_a_rotation_of_the_map() -> None:
    theta = np.radians(2.0)
    R = np.array([[np.cos(theta), -np.sin(theta)], [np.sin(theta), np.cos(theta)]])
    f = _field(lambda xy: np.column_stack([xy @ (R - np.eye(2)).T, np.zeros(len(xy))]))
    p = np.array([[1.0, 2.0, 0.0], [-10.0, 5.0, 0.0]])
    off = f.heading_offset_rad(p, np.array([0.3, -2.0]))
    np.testing.assert_allclose(off, -theta, atol=1e-12)


def test_difference_operators_see_only_what_they_penalize() -> None:
    grid = FieldGrid.covering(np.array([[0.0, 0.0], [40.0, 30.0]]), 10.0)
    xy = grid.node_xy_m()
    D2, D1 = grid.second_differences(), grid.first_differences()
    affine = 0.01 * xy[:, 0] - 0.02 * xy[:, 1] + 3.0
    assert np.abs(D2 @ affine).max() < 1e-12
    assert np.abs(D1 @ np.full(len(xy), 2.5)).max() < 1e-12
    assert np.abs(D1 @ affine).max() == pytest.approx(0.2, rel=1e-9)
    assert np.abs(D2 @ (0.001 * xy[:, 0] ** 2)).max() == pytest.approx(0.2, rel=1e-9)


def test_outside_the_grid_the_edge_holds() -> None:
    f = _field(_affine)
    inside = np.array([[30.0, 0.0, 0.0]])
    far = np.array([[80.0, 0.0, 0.0]])
    edge_x = f.grid.origin_xy_m[0] + f.grid.spacing_m * (f.grid.shape[0] - 1)
    np.testing.assert_allclose(f.displacement(far), _affine(np.array([[edge_x, 0.0]])), atol=1e-12)
    assert np.isfinite(f.displacement(inside)).all()


def test_file_form_round_trips_and_refuses_other_data() -> None:
    f = _field(_affine)
    g = DisplacementField.from_dict(f.to_dict())
    p = np.random.default_rng(2).uniform(-20, 20, (50, 3))
    np.testing.assert_allclose(g.displacement(p), f.displacement(p), atol=1e-5)
    with pytest.raises(DataError, match="not a displacement field"):
        DisplacementField.from_dict({"format": "other"})
    bad = f.to_dict()
    bad["values_m"] = bad["values_m"][:-1]
    with pytest.raises(DataError, match="malformed"):
        DisplacementField.from_dict(bad)
    with pytest.raises(InputError, match="spacing_m"):
        FieldGrid(np.zeros(2), 0.0, (3, 3))
    with pytest.raises(InputError, match="values"):
        DisplacementField(f.grid, np.zeros((3, 3)))


def test_a_path_taught_on_a_turned_shifted_map_comes_back_straight() -> None:
    from virtr.core import se3
    from virtr.core.types import TeachPath
    from virtr.correct.route import corrected_path

    theta = np.radians(3.0)
    R = np.array([[np.cos(theta), -np.sin(theta)], [np.sin(theta), np.cos(theta)]])
    shift = np.array([0.4, -0.2])
    f = _field(lambda xy: np.column_stack([xy @ (R - np.eye(2)).T + shift, np.zeros(len(xy))]))
    # the metric path: along x at y = 2; the map shows it turned by 3 degrees and shifted
    metric = np.stack([se3.pose_from_xyz_yaw(x, 2.0, 0.0, 0.0) for x in np.arange(-20, 20, 1.0)])
    taught = metric.copy()
    taught[:, :3, 3] = f.apply(metric[:, :3, 3])
    taught[:, :2, :2] = R @ metric[:, :2, :2]
    back = corrected_path(TeachPath(np.arange(len(metric)) * 50_000_000, taught), f)
    np.testing.assert_allclose(back.T_map_base[:, :3, 3], metric[:, :3, 3], atol=1e-8)
    np.testing.assert_allclose(se3.yaw_of(back.T_map_base), 0.0, atol=1e-9)
