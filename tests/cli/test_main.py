"""The command line: help texts, exit codes and one-line errors."""

import pytest

from virtr.cli.main import build_parser, main


def _help(capsys, argv):
    with pytest.raises(SystemExit) as e:
        main(argv)
    assert e.value.code == 0
    return capsys.readouterr().out


def test_top_level_help_lists_stages(capsys):
    out = _help(capsys, ["--help"])
    for cmd in ("world", "sim", "demo"):
        assert cmd in out


@pytest.mark.parametrize(
    "argv, words",
    [
        (["sim", "drive", "--help"], ["m/s", "metres", "--storage", "summary.json"]),
        (["demo", "--help"], ["--repeats", "--route-length"]),
        (["world", "--help"], ["--preset", "--seed", "--preview"]),
    ],
)
def test_subcommand_help_explains_options_with_units(capsys, argv, words):
    out = _help(capsys, argv)
    for w in words:
        assert w in out


def test_every_option_has_help_text():
    parser = build_parser()
    stack = [parser]
    while stack:
        p = stack.pop()
        for action in p._actions:
            if action.dest in ("help", "version"):
                continue
            if hasattr(action, "choices") and isinstance(action.choices, dict):
                stack.extend(action.choices.values())
                continue
            assert action.help, f"{p.prog} {action.option_strings} has no help"


def test_missing_site_is_a_one_line_error(tmp_path, capsys):
    code = main(["sim", "drive", "--site", str(tmp_path / "nope"), "--out", str(tmp_path / "b")])
    err = capsys.readouterr().err
    assert code == 2
    assert err.startswith("virtr sim drive: error:")
    assert len(err.strip().splitlines()) == 1
    assert "virtr world" in err
    assert not (tmp_path / "b").exists()


def test_bad_number_is_rejected_by_the_parser(tmp_path, capsys):
    assert main(["sim", "drive", "--site", ".", "--out", "b", "--speed", "-1"]) == 2
    err = capsys.readouterr().err
    assert "--speed" in err and "allowed range 0 < x <= 5 m/s" in err
    assert len(err.strip().splitlines()) == 1 and "virtr sim drive --help" in err


def test_world_then_drive_end_to_end(tmp_path, capsys):
    import json

    from virtr.io.rosbag import read_bag_topics
    from virtr.world.store import load_world

    site = tmp_path / "site"
    low = ["--ground-spacing", "2.0", "--heightfield-resolution", "0.5"]
    assert main(["world", "--preset", "grassy", "--out", str(site), "--seed", "3", *low,
                 "--preview", "--markers-offset", "1.0"]) == 0  # fmt: skip
    summary = json.loads((site / "truth" / "summary.json").read_text())
    assert summary["figures"]["preset"] == "grassy"
    assert summary["figures"]["markers"] >= 10
    assert summary["config"]["ground_spacing_m"] == 2.0
    assert (site / "preview.png").stat().st_size > 10_000
    assert json.loads((site / "site.json").read_text())["geo_origin"]["datum"] == "WGS84"
    assert main(["world", "--site", str(site), "--repeat-day", "day2", "--pedestrians", "3"]) == 0
    day2 = load_world(site, variant="day2")
    assert len(day2.pedestrians) == 3
    assert len(load_world(site).pedestrians) == 0
    bag = tmp_path / "bag"
    code = main(["sim", "drive", "--site", str(site), "--out", str(bag), "--max-distance", "2",
                 "--lidar", "os1-64-512", "--storage", "sqlite3"])  # fmt: skip
    assert code == 0
    figures = json.loads((bag / "summary.json").read_text())["figures"]
    assert 1.5 <= figures["distance_m"] <= 3.0
    assert read_bag_topics(bag)["/ouster/points"][1] == figures["num_scans"] > 5
    assert "drove" in capsys.readouterr().out


def test_corrupt_world_mesh_is_a_clear_error(tmp_path, capsys):
    site = tmp_path / "site"
    low = ["--ground-spacing", "4.0", "--heightfield-resolution", "1.0"]
    assert main(["world", "--preset", "grassy", "--out", str(site), *low]) == 0
    ply = site / "truth" / "world.ply"
    ply.write_bytes(ply.read_bytes()[: ply.stat().st_size // 2])
    code = main(["sim", "drive", "--site", str(site), "--out", str(tmp_path / "b")])
    err = capsys.readouterr().err
    assert code == 2
    assert "world.ply" in err and "virtr world" in err
    assert len(err.strip().splitlines()) == 1
    assert not (tmp_path / "b").exists()


def test_unknown_preset_names_the_valid_ones(tmp_path, capsys):
    assert main(["world", "--preset", "moon", "--out", str(tmp_path / "s")]) == 2
    err = capsys.readouterr().err
    assert "moon" in err and "parking" in err and "grassy" in err
    assert not (tmp_path / "s").exists()


def test_survey_writes_photos_and_summary(tmp_path):
    import json

    from virtr.io.exif import read_gps

    site = tmp_path / "site"
    low = ["--ground-spacing", "2.0", "--heightfield-resolution", "0.5"]
    assert main(["world", "--preset", "grassy", "--out", str(site), *low]) == 0
    small = ["--width", "160", "--height", "90"]
    assert main(["survey", "--site", str(site), "--density", "0.02", *small]) == 0
    figures = json.loads((site / "images" / "summary.json").read_text())["figures"]
    photos = sorted((site / "images").glob("*.jpg"))
    assert len(photos) == figures["num_photos"] > 50
    lat, lon, _alt = read_gps(photos[0])
    origin = json.loads((site / "site.json").read_text())["geo_origin"]
    assert abs(lat - origin["lat_deg"]) < 1e-3 and abs(lon - origin["lon_deg"]) < 1e-3
    assert figures["realism"]["name"] == "drone"  # the default: a real drone camera
    assert (
        main(["survey", "--site", str(site), "--density", "0.01", "--realism", "ideal", *small])
        == 2  # other settings: the photos are not replaced without --overwrite
    )
    argv = ["survey", "--site", str(site), "--density", "0.01", "--realism", "ideal", *small]
    assert main([*argv, "--overwrite"]) == 0  # the old photos are kept in SITE/backups/
    assert len(list((site / "images").glob("*.jpg"))) < len(photos)
    summary = json.loads((site / "images" / "survey_summary.json").read_text())
    assert summary["realism"] == {"name": "ideal", "seed": 0, "exact_intrinsics": True}


def test_survey_lays_out_surveys_and_marks_ground_control_targets(tmp_path, capsys):
    from virtr.io.gcp import read_gcp_list

    site = tmp_path / "site"
    low = ["--ground-spacing", "2.0", "--heightfield-resolution", "0.5"]
    assert main(["world", "--preset", "grassy", "--out", str(site), *low]) == 0
    tiny = ["--density", "0.02", "--width", "320", "--height", "180", "--no-forward"]
    assert main(["survey", "--site", str(site), *tiny, "--gcp", "4"]) == 2  # before rendering
    assert "--width" in capsys.readouterr().err and not (site / "images").exists()
    small = ["--density", "0.02", "--width", "640", "--height", "360", "--no-forward"]
    assert main(["survey", "--site", str(site), *small, "--gcp", "4"]) == 0
    out = capsys.readouterr().out
    assert "4 ground control targets" in out and "--gcp" in out
    gcps = read_gcp_list(site / "images" / "gcp_list.txt")
    assert len(gcps.points) == 4 and gcps.heights_known
    assert all(len(p.observations) >= 2 for p in gcps.points)
    assert (site / "truth" / "gcp_targets.json").is_file()
    # a survey without targets replaces the old one whole: no stale list or truth is left
    assert main(["survey", "--site", str(site), *small, "--overwrite"]) == 0
    assert not (site / "images" / "gcp_list.txt").exists()
    assert not (site / "truth" / "gcp_targets.json").exists()
    assert main(["survey", "--site", str(site), *small, "--gcp", "-1"]) == 2
