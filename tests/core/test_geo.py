"""WGS84 <-> ENU conversions against known values and round trips."""

import numpy as np
import pytest

from virtr.core import geo
from virtr.core.errors import InputError


def test_ecef_known_value():
    # On the equator at the prime meridian, ECEF x is the semi-major axis plus the height.
    np.testing.assert_allclose(geo.geodetic_to_ecef([[0.0, 0.0, 10.0]]), [[6378147.0, 0, 0]])
    np.testing.assert_allclose(
        geo.geodetic_to_ecef([[90.0, 0.0, 0.0]])[0, 2], 6356752.314245, atol=1e-3
    )


def test_enu_axes_and_round_trip():
    o = (43.6577, -79.3972, 120.0)
    # 1e-4 deg of latitude is ~11.1 m north; of longitude ~8.05 m east at this latitude.
    enu = geo.geodetic_to_enu([[o[0] + 1e-4, o[1], o[2]], [o[0], o[1] + 1e-4, o[2]]], *o)
    assert enu[0, 1] == pytest.approx(11.1, abs=0.05) and abs(enu[0, 0]) < 1e-6
    assert enu[1, 0] == pytest.approx(8.05, abs=0.05) and abs(enu[1, 1]) < 1e-3
    rng = np.random.default_rng(0)
    pts = rng.uniform(-500, 500, size=(100, 3))
    back = geo.geodetic_to_enu(geo.enu_to_geodetic(pts, *o), *o)
    np.testing.assert_allclose(back, pts, atol=1e-6)


def test_bad_coordinates():
    with pytest.raises(InputError):
        geo.geodetic_to_ecef([[95.0, 0.0, 0.0]])
    with pytest.raises(InputError):
        geo.enu_to_geodetic([[np.nan, 0.0, 0.0]], 0, 0, 0)
