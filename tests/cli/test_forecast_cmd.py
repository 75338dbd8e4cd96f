"""``virtr forecast`` on a tiny twin site, ``route show``'s forecast column, the teach page's
forecast endpoint, and bad input (missing route, no teach map) (~20 s)."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

from virtr.cli.main import main

pytestmark = pytest.mark.filterwarnings("ignore:.*httpx2")  # starlette >= 1 prefers httpx2

sys.path.insert(0, str(Path(__file__).parents[1] / "teach"))

from sites import build_site  # noqa: E402


@pytest.fixture(scope="module")
def site(tmp_path_factory) -> Path:
    """The teach tests' coarse parking site (recon: the truth DSM, no mesh) with a 30 m
    route along the south side of the lot, taught and mapped."""
    site = build_site(tmp_path_factory.mktemp("fc") / "site")
    wp = site.parent / "wp.csv"
    wp.write_text("x,y\n-30,-33\n0,-33\n")
    assert main(["teach", "--site", str(site), "--route", "south", "--waypoints", str(wp)]) == 0
    assert main(["map", "--site", str(site), "--route", "south", "--voxel", "0.9"]) == 0
    return site


def test_forecast_cli_outputs_and_route_show(site, capsys):
    capsys.readouterr()
    assert main(["route", "show", "--site", str(site), "--route", "south"]) == 0
    assert json.loads(capsys.readouterr().out)["forecast"] == "not run"
    argv = ["forecast", "--site", str(site), "--route", "south", "--spacing", "2.5"]
    assert main(argv) == 0
    printed = capsys.readouterr().out
    out = site / "routes" / "south" / "forecast"
    assert {p.name for p in out.iterdir()} == {
        "forecast.json", "forecast.geojson", "forecast.png", "summary.json"
    }  # fmt: skip
    fc = json.loads((out / "forecast.json").read_text())
    assert fc["route"] == "south" and fc["mesh_source"].startswith("grid of SITE/recon")
    assert fc["route_length_m"] == pytest.approx(30.0, abs=3.0)
    assert fc["num_stretches"] == 6  # 5 m stretches (a short last piece joins the one before)
    smp = fc["samples"]
    assert len(smp["arc_length_m"]) == 12  # one scan every 2.5 m
    assert all(n > 1000 for n in smp["num_points"])  # scans from the recon's DSM
    # the DSM of the lot (cars, lamp posts, kerbs) pins the pose where the scans look at it
    assert max(fc["samples"]["matched_ratio"]) > 0.45
    gj = json.loads((out / "forecast.geojson").read_text())
    assert len(gj["features"]) == 6
    assert all(f["properties"]["quality"] in ("good", "weak") for f in gj["features"])
    assert (out / "forecast.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert f"{fc['num_weak_stretches']} of 6 stretches weak" in printed
    assert main(["route", "show", "--site", str(site), "--route", "south"]) == 0
    col = json.loads(capsys.readouterr().out)["forecast"]
    assert col["stretches"] == 6 and col["stale"] is False
    assert col["weak_share"] == pytest.approx(fc["weak_share"], abs=1e-4)


def test_teach_page_serves_the_forecast(site):
    pytest.importorskip("starlette")
    from starlette.testclient import TestClient

    from virtr.ui.app import build_drive_app
    from virtr.ui.config import ServerConfig

    if not (site / "routes" / "south" / "forecast" / "forecast.json").is_file():
        assert main(["forecast", "--site", str(site), "--route", "south", "--spacing", "2.5"]) == 0
    fc = json.loads((site / "routes" / "south" / "forecast" / "forecast.json").read_text())
    app = build_drive_app(site, "south", server=ServerConfig(port=0))
    with TestClient(app.app, base_url="http://127.0.0.1:8765") as c:
        r = c.get("/api/forecast")
        assert r.status_code == 200
        routes = r.json()["routes"]
        assert list(routes) == ["south"]
        assert routes["south"]["stretches"] == 6
        assert len(routes["south"]["weak"]) == fc["num_weak_stretches"]
        html = c.get("/").text
        assert 'id="forecast"' in html and 'id="fc-list"' in html


def test_bad_input_names_the_fixing_command(site, capsys):
    capsys.readouterr()
    assert main(["forecast", "--site", str(site), "--route", "nope"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "nope" in err and "virtr teach" in err
    (site / "routes" / "taught_only").mkdir()
    (site / "routes" / "taught_only" / "teach_path.csv").write_text("")
    assert main(["forecast", "--site", str(site), "--route", "taught_only"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "virtr map" in err and "taught_only" in err
