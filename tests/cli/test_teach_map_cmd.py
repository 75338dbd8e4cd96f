"""teach -> map -> route list/show/export/delete from the command line on a small twin site."""

import json

import pytest

from virtr.cli.main import main
from virtr.graph import GraphStore
from virtr.io.rosbag import read_bag_topics


@pytest.fixture(scope="module")
def site(tmp_path_factory):
    site = tmp_path_factory.mktemp("twin") / "site"
    low = ["--ground-spacing", "2.0", "--heightfield-resolution", "0.5"]
    assert main(["world", "--preset", "grassy", "--out", str(site), *low]) == 0
    argv = ["reconstruct", "--site", str(site), "--backend", "model", "--point-spacing", "0.5"]
    assert main(argv) == 0
    return site


def test_teach_map_and_route_commands(site, tmp_path, capsys):
    wp = tmp_path / "wp.csv"
    wp.write_text("x,y\n-30,-10\n0,-10\n10,5\n")
    assert main(["teach", "--site", str(site), "--route", "r1", "--waypoints", str(wp)]) == 0
    teach = json.loads((site / "routes" / "r1" / "summary.json").read_text())["figures"]
    assert teach["length_m"] == pytest.approx(30 + 18.0, abs=3.0)
    assert teach["cross_track_planned_rmse_m"] < 0.1
    assert main(["map", "--site", str(site), "--route", "r1", "--voxel", "1.2"]) == 0
    with GraphStore.open(site / "routes" / "r1" / "graph.sqlite") as g:
        assert g.counts()["vertices"] > teach["length_m"] / 0.3 * 0.9
        assert g.metadata["params"]["voxel_size_m"] == 1.2
    capsys.readouterr()
    assert main(["route", "list", "--site", str(site)]) == 0
    assert capsys.readouterr().out.split() == ["r1"]
    assert main(["route", "show", "--site", str(site), "--route", "r1"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["map_matches_current_recon"] is True
    out = tmp_path / "export"
    assert main(["route", "export", "--site", str(site), "--route", "r1", "--out", str(out)]) == 0
    assert read_bag_topics(out / "teach_map")["/teach_map/path"][1] == 1
    geo = json.loads((out / "path.geojson").read_text())
    assert geo["type"] == "FeatureCollection"
    assert main(["route", "delete", "--site", str(site), "--route", "r1"]) == 0
    assert not (site / "routes" / "r1").exists()


def test_map_without_teach_and_unknown_route(site, capsys):
    assert main(["map", "--site", str(site), "--route", "nope"]) == 2
    assert "virtr teach" in capsys.readouterr().err
    assert main(["route", "show", "--site", str(site), "--route", "nope"]) == 2
    assert "nope" in capsys.readouterr().err
