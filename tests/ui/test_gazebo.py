"""``virtr export gazebo``: the SDF world parses and holds the key elements."""

from __future__ import annotations

import argparse
import json
import struct
import xml.etree.ElementTree as ET

import pytest

from virtr.cli import export_cmd
from virtr.io import gazebo


def test_gazebo_doc_example():
    import doctest

    assert doctest.testmod(gazebo).failed == 0


def _parse(argv):
    parser = argparse.ArgumentParser(prog="virtr")
    export_cmd.register(parser.add_subparsers(dest="command", required=True))
    return parser.parse_args(argv)


def test_export_gazebo_writes_a_valid_sdf_world(ui_site, tmp_path, capsys):
    out = tmp_path / "gz"
    args = _parse(["export", "gazebo", "--site", str(ui_site), "--out", str(out),
                   "--collision-triangles", "2000", "--visual-triangles", "20000"])  # fmt: skip
    assert args.func(args) == 0
    root = ET.parse(out / "world.sdf").getroot()
    assert root.tag == "sdf" and root.get("version") == "1.9"
    w = root.find("world")
    site = json.loads((ui_site / "site.json").read_text())["geo_origin"]
    sc = w.find("spherical_coordinates")
    assert sc.findtext("surface_model") == "EARTH_WGS84"
    assert sc.findtext("world_frame_orientation") == "ENU"
    assert float(sc.findtext("latitude_deg")) == pytest.approx(site["lat_deg"], abs=1e-12)
    assert float(sc.findtext("longitude_deg")) == pytest.approx(site["lon_deg"], abs=1e-12)
    assert float(sc.findtext("elevation")) == pytest.approx(site.get("alt_m", 0.0))
    link = w.find("model[@name='site']/link")
    assert w.findtext("model[@name='site']/static") == "true"
    vis = link.findtext("visual/geometry/mesh/uri")
    col = link.findtext("collision/geometry/mesh/uri")
    assert (out / vis).is_file() and (out / col).is_file()
    assert {p.get("name") for p in w.findall("plugin")} >= {"gz::sim::systems::Physics"}
    # The collision mesh is simplified: binary STL with <= 2000 triangles.
    n = struct.unpack("<I", (out / col).read_bytes()[80:84])[0]
    assert 100 < n <= 2000 and (out / col).stat().st_size == 84 + 50 * n
    # The visual is textured with the orthophoto (UVs in [0, 1]).
    text = (out / vis).read_text()
    assert "mtllib visual.mtl" in text and (out / "meshes" / "texture.png").is_file()
    uv = [tuple(map(float, ln.split()[1:])) for ln in text.splitlines() if ln.startswith("vt ")]
    assert uv and all(-1e-6 <= u <= 1 + 1e-6 and -1e-6 <= v <= 1 + 1e-6 for u, v in uv)
    nf = sum(ln.startswith("f ") for ln in text.splitlines())
    assert 1000 < nf <= 20000
    assert json.loads((out / "summary.json").read_text())["command"] == "export gazebo"
    assert "world.sdf" in capsys.readouterr().out


def test_export_gazebo_without_geo_origin_says_how_to_fix(ui_site, tmp_path):
    from virtr.core.errors import DataError

    (ui_site / "site.json").unlink()
    args = _parse(["export", "gazebo", "--site", str(ui_site), "--out", str(tmp_path / "g")])
    with pytest.raises(DataError, match="site.json"):
        args.func(args)
