"""OpenDroneMap gcp_list.txt: the real COPR list, projections, malformed files."""

from __future__ import annotations

import numpy as np
import pytest

from shared_data import SHARED_DATA
from virtr.core.errors import DataError, InputError
from virtr.io.gcp import check_names, read_gcp_list

COPR_GCP = SHARED_DATA / "aerial" / "copr" / "gcp_list.txt"
COPR_WGS84 = SHARED_DATA / "aerial" / "copr" / "gcp_list_noimg.txt"


@pytest.mark.skipif(not COPR_GCP.is_file(), reason="shared COPR data not found")
def test_copr_list_has_10_points_27_marks_and_unknown_heights():
    g = read_gcp_list(COPR_GCP)
    assert g.crs.startswith("+proj=utm +zone=11")
    assert len(g.points) == 10
    assert sum(len(p.observations) for p in g.points) == 27
    assert not g.heights_known
    views = {p.name: len(p.observations) for p in g.points}
    assert views["gcp00"] == 1 and views["gcp01"] == 2 and views["gcp02"] == 3
    o = g.by_name()["gcp02"].observations[0]
    assert o.image == "IMG_0037.jpg" and o.line == 2
    np.testing.assert_allclose(o.px, [1804.6863919986577, 1146.8975740743804])


@pytest.mark.skipif(not COPR_WGS84.is_file(), reason="shared COPR data not found")
def test_copr_utm_converts_to_the_published_wgs84_within_2_cm():
    """gcp_list_noimg.txt gives the same targets in WGS84 (its names are shifted by one)."""
    llh = read_gcp_list(COPR_GCP).wgs84_llh()
    ref = np.array(
        [
            [float(v) for v in ln.split()[1:3]][::-1]
            for ln in COPR_WGS84.read_text().split("\n")[1:]
            if ln.strip()
        ]
    )
    d_deg = np.abs(llh[:, None, :2] - ref[None, :, :2]).max(axis=2).min(axis=1)
    assert d_deg.max() * 111_000 < 0.02  # every UTM point has a WGS84 twin within 2 cm


def _write(tmp_path, text):
    p = tmp_path / "gcp_list.txt"
    p.write_text(text)
    return p


def test_epsg_and_wgs84_utm_lines_and_names_from_coordinates(tmp_path):
    p = _write(
        tmp_path,
        "EPSG:32611\n235269.88 3811198.11 5.5 10 20 a.jpg\n"
        "235269.88 3811198.11 5.5 30 40 b.jpg  # comment\n\n235262.5 3811203.5 2 1 2 a.jpg\n",
    )
    g = read_gcp_list(p)
    assert g.crs == "EPSG:32611" and g.heights_known
    assert [len(q.observations) for q in g.points] == [2, 1]
    assert g.points[0].name.startswith("gcp@235269.880")
    assert read_gcp_list(_write(tmp_path, "WGS84 UTM 11S\n1 2 0 3 4 a.jpg g\n")).crs == "EPSG:32711"


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("", "empty"),
        ("UTM 99N\n", "zone"),
        ("NAD27 whatever\n", "CRS line"),
        ("EPSG:32611\n1 2 3 4 a.jpg\n", ":2: 5 fields"),
        ("EPSG:32611\n1 2 x 4 5 a.jpg\n", "non-numeric"),
        ("EPSG:32611\n1 2 3 -4 5 a.jpg\n", "negative pixel"),
        ("EPSG:32611\n1 2 3 4 5 a.jpg g\n9 2 3 4 5 b.jpg g\n", "one position"),
        ("EPSG:32611\n", "no ground control points"),
    ],
)
def test_malformed_files_raise_data_errors_naming_the_fix(tmp_path, text, match):
    with pytest.raises(DataError, match=match):
        read_gcp_list(_write(tmp_path, text))


def test_missing_file_and_unknown_checkpoint_names(tmp_path):
    with pytest.raises(DataError, match="does not exist"):
        read_gcp_list(tmp_path / "nope.txt")
    g = read_gcp_list(_write(tmp_path, "EPSG:32611\n1 2 0 4 5 a.jpg g1\n"))
    assert check_names(g, ["g1"]) == ("g1",)
    with pytest.raises(InputError, match="its points are g1"):
        check_names(g, ["g2"])


def test_a_wrong_zone_is_reported_when_converting(tmp_path):
    g = read_gcp_list(_write(tmp_path, "EPSG:4326\n500 3811198 0 4 5 a.jpg g1\n"))
    with pytest.raises(DataError, match="cannot be converted"):
        g.wgs84_llh()
