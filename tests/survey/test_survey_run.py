"""run_survey end to end on a small synthetic site: files, EXIF vs truth, re-runs, errors."""

from __future__ import annotations

import json

import numpy as np
import pytest
from survey_worlds import box_world

from virtr.core.errors import ConfigError, DataError, InputError
from virtr.core.geo import geodetic_to_enu
from virtr.io.exif import read_focal, read_gps
from virtr.survey import SurveyConfig, read_cameras, run_survey
from virtr.survey.plan import plan_survey
from virtr.survey.realism import IDEAL, CameraRealism
from virtr.world.model import World, WorldMesh

SMALL = dict(width_px=96, height_px=54)


@pytest.fixture(scope="module")
def world() -> World:
    return box_world()


def test_survey_writes_photos_with_gps_matching_the_true_cameras(tmp_path, world):
    from PIL import Image

    site = tmp_path / "site"
    cfg = SurveyConfig(density=0.05, realism=IDEAL, **SMALL)  # exact GPS
    res = run_survey(site, cfg, world=world)
    names, T, cam = read_cameras(site / "truth" / "survey_cameras.json")
    files = sorted(p.name for p in (site / "images").glob("*.jpg"))
    assert files == names == [f"img_{i:05d}.jpg" for i in range(res.num_photos)]
    counts = res.figures["photos_per_pass"]
    assert sum(counts.values()) == res.num_photos and min(counts.values()) > 0
    assert res.figures["ms_per_photo"] > 0
    summary = json.loads((site / "images" / "survey_summary.json").read_text())
    assert summary["generator"] == "virtr survey" and summary["config"]["density"] == 0.05
    truth = json.loads((site / "truth" / "survey_cameras.json").read_text())["images"]
    assert [r["pass"] for r in truth[:1]] == ["nadir"] and truth[-1]["pass"] == "oblique"
    o = world.geo_origin
    stamps = []
    for i in range(0, len(names), 7):
        p = site / "images" / names[i]
        lat, lon, alt = read_gps(p)
        assert abs(lat - truth[i]["lat_deg"]) < 1e-6 and abs(lon - truth[i]["lon_deg"]) < 1e-6
        assert abs(alt - truth[i]["alt_m"]) < 0.01
        enu = geodetic_to_enu(np.array([[lat, lon, alt]]), o.lat_deg, o.lon_deg, o.alt_m)[0]
        assert np.allclose(enu, T[i][:3, 3], atol=0.01)
        f = read_focal(p)
        assert f.focal_px == pytest.approx(cam.fx, abs=1e-3)
        with Image.open(p) as im:
            assert im.size == (96, 54)
            exif = im.getexif()
            ex = exif.get_ifd(0x8769)
        assert exif[272] == "virtr twin"
        stamps.append(ex[0x9003] + "." + ex[0x9291])
    assert stamps == sorted(stamps) and len(set(stamps)) == len(stamps)
    assert not [p for p in site.iterdir() if p.name.startswith(".")]


def test_rerun_replaces_the_image_set_without_stale_photos(tmp_path, world):
    site = tmp_path / "site"
    dense = run_survey(site, SurveyConfig(density=0.08, **SMALL), world=world)
    sparse = run_survey(site, SurveyConfig(density=0.03, **SMALL), world=world)
    assert sparse.num_photos < dense.num_photos
    assert len(list((site / "images").glob("*.jpg"))) == sparse.num_photos
    names, T, _ = read_cameras(site / "truth" / "survey_cameras.json")
    assert len(names) == sparse.num_photos
    assert not [p for p in site.iterdir() if p.name.startswith(".")]


def test_refuses_to_replace_foreign_photos(tmp_path, world):
    site = tmp_path / "site"
    (site / "images").mkdir(parents=True)
    (site / "images" / "DJI_0001.JPG").write_bytes(b"real photo")
    with pytest.raises(InputError, match="not written by"):
        run_survey(site, SurveyConfig(density=0.03, **SMALL), world=world)
    assert (site / "images" / "DJI_0001.JPG").exists()


def test_site_without_world_raises_data_error(tmp_path):
    with pytest.raises(DataError, match="does not exist"):
        run_survey(tmp_path / "nosite", SurveyConfig(density=0.03))
    (tmp_path / "site").mkdir()
    with pytest.raises(DataError, match="no ground-truth world"):
        run_survey(tmp_path / "site", SurveyConfig(density=0.03))


def test_empty_mesh_and_bad_config_raise(tmp_path, world):
    empty = WorldMesh(
        np.zeros((0, 3)),
        np.zeros((0, 3), np.int32),
        np.zeros((0, 3), np.uint8),
        np.zeros(0, np.uint8),
    )
    import dataclasses

    with pytest.raises(InputError, match="empty"):
        run_survey(
            tmp_path / "s", SurveyConfig(**SMALL), world=dataclasses.replace(world, mesh=empty)
        )
    assert not (tmp_path / "s" / "images").exists()
    with pytest.raises(ConfigError, match="density"):
        SurveyConfig(density=0)
    with pytest.raises(ConfigError, match="SurveyConfig"):
        run_survey(tmp_path / "s", {"density": 0.1}, world=world)


@pytest.mark.parametrize("realism", ["ideal", "drone"])
def test_plan_matches_written_cameras(tmp_path, world, realism):
    cfg = SurveyConfig(density=0.03, realism=CameraRealism.preset(realism), **SMALL)
    run_survey(tmp_path / "site", cfg, world=world)
    _, T, _ = read_cameras(tmp_path / "site" / "truth" / "survey_cameras.json")
    hf = world.heightfield
    plan = plan_survey(
        cfg,
        world.extent_xy_m,
        world.default_route_xy_m,
        hf.sample,
        lambda xy: hf.sample(xy, "surface"),
    )
    assert np.allclose(T[:, :3, 3], plan.T_map_cam[:, :3, 3], atol=1e-12)
    # the drone's true attitude departs from the plan by its jitter (0.3-0.5 deg sigma)
    cos = (np.einsum("nij,nij->n", T[:, :3, :3], plan.T_map_cam[:, :3, :3]) - 1) / 2
    ang = np.degrees(np.arccos(np.clip(cos, -1, 1)))
    if realism == "ideal":
        assert np.allclose(T, plan.T_map_cam, atol=1e-12)
    else:
        assert 0.1 < np.median(ang) < 1.5 and ang.max() < 4.0


def test_survey_loads_the_site_world_from_the_store(tmp_path, world):
    from virtr.world.store import save_world

    site = tmp_path / "site"
    save_world(world, site)
    res = run_survey(site, SurveyConfig(density=0.03, **SMALL))
    assert res.num_photos == len(list((site / "images").glob("*.jpg")))
    assert (site / "truth" / "world.ply").exists()  # the world is left alone
    # A truth folder holding only the survey's own cameras is still a site without a world.
    (site / "truth" / "world.ply").unlink()
    with pytest.raises(DataError):
        run_survey(site, SurveyConfig(density=0.03, **SMALL))
