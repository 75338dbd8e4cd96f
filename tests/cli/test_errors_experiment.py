"""`virtr experiment`, `virtr sweep` and `virtr demo` refuse bad input before the first world
is built, and never resume into a folder they did not write with the same settings.

Table-driven (issue 16); errors_harness.py says what every case asserts. Before these checks
an unknown preset, an unknown LiDAR, a seed at the top of its range or a grid value of nan or
1e308 was found only after the world stage had written into OUT (or inside a user's folder or
the site itself), and a resumed experiment with other settings mixed its results into the old.
"""

from __future__ import annotations

import json

import pytest
from errors_harness import Case, places, read_only_below, run_case

E = ("experiment", "--out", "{tmp}/e")
W = ("sweep", "--out", "{tmp}/s")
G = ("--grid", "noise=0.1")
M = ("demo", "--out", "{tmp}/d")


def _e(id: str, *extra: str, fix: tuple[str, ...] = (), **kw) -> Case:
    return Case(f"experiment-{id}", (*E, *extra), fix=fix, **kw)


def _w(id: str, *extra: str, fix: tuple[str, ...] = (), **kw) -> Case:
    return Case(f"sweep-{id}", (*W, *extra), fix=fix, **kw)


def _m(id: str, *extra: str, fix: tuple[str, ...] = (), **kw) -> Case:
    return Case(f"demo-{id}", (*M, *extra), fix=fix, **kw)


def _user_folder(tmp):
    for name in ("e", "s", "d"):
        (tmp / name).mkdir()
        (tmp / name / "notes.txt").write_text("a user's notes\n")


def _earlier(command: str):
    """An earlier run's OUT (e, s, d) made with ``--seed 99`` (the same options otherwise: for
    experiment and demo the settings file the runner writes; for sweep a partial one)."""

    def setup(tmp):
        from virtr.cli.experiment_cmd import experiment_config
        from virtr.cli.main import build_parser
        from virtr.experiment.runner import experiment_settings

        if command == "sweep":
            marker, data = "sweep_config.json", {"seed": 99}
        else:
            args = build_parser().parse_args([command, "--out", "x", "--seed", "99"])
            cfg = experiment_config(args, ("parking",), (2,))
            marker, data = "experiment_config.json", experiment_settings(cfg)
        for name in ("e", "s", "d"):
            (tmp / name).mkdir()
            (tmp / name / marker).write_text(json.dumps(data))

    return setup


CASES = [
    # experiment: OUT
    Case(
        "experiment-out-is-a-file",
        ("experiment", "--out", "{file}"),
        fix=("is a file, not a folder",),
    ),  # fmt: skip
    Case("experiment-out-under-a-file", ("experiment", "--out", "{file}/x"), fix=("is a file",)),
    Case("experiment-out-empty", ("experiment", "--out", ""), fix=("empty path",)),
    Case(
        "experiment-out-is-the-site",
        ("experiment", "--out", "{site}"),
        fix=("no virtr experiment wrote", "new folder"),
    ),  # fmt: skip
    _e("out-users-folder", setup=_user_folder, fix=("no virtr experiment wrote",)),
    _e(
        "out-other-settings",
        setup=_earlier("experiment"),
        fix=("other settings (seed)", "new --out"),
    ),  # fmt: skip
    # experiment: presets, counts, LiDAR, seeds, engine
    _e("preset-unknown", "--preset", "moon", fix=("moon", "parking")),
    _e("preset-twice", "--preset", "parking", "--preset", "parking", fix=("twice",)),
    _e("paper-preset-unknown", "--paper", "--preset", "moon", fix=("moon", "parking")),
    _e("paper-preset-twice", "--paper", "--preset", "dome", "--preset", "dome", fix=("twice",)),
    _e("nothing-to-run", "--no-ltr", "--no-virtr", fix=("virtual", "ltr")),
    _e("correct-without-virtr", "--no-virtr", "--correct", fix=("--correct", "--no-virtr")),
    _e("paper-with-repeats", "--paper", "--repeats", "3", fix=("--paper", "drop --repeats")),
    _e("repeats-zero", "--repeats", "0", fix=("--repeats", "1 <= n <= 1000")),
    _e("repeats-negative", "--repeats", "-1", fix=("--repeats",)),
    _e("repeats-huge", "--repeats", "1000000000", fix=("--repeats", "1000")),
    _e("workers-zero", "--workers", "0", fix=("--workers",)),
    _e("workers-huge", "--workers", "100000", fix=("--workers", "256")),
    _e("route-length-nan", "--route-length", "nan", fix=("--route-length", "finite")),
    _e("route-length-1e308", "--route-length", "1e308", fix=("--route-length", "100000 m")),
    _e("route-length-tiny", "--route-length", "1e-9", fix=("--route-length", "5 <= x")),
    _e("lidar-unknown", "--lidar", "vlp-16", fix=("--lidar", "os1-128")),
    _e("seed-negative", "--seed", "-1", fix=("--seed",)),
    _e("seed-runs-past-the-end", "--seed", "4294967295", fix=("--seed", "smaller")),
    _e("engine-unknown", "--engine", "spark", fix=("--engine", "ray")),
    _e("ray-address-without-ray", "--ray-address", "auto", fix=("--engine ray",)),
    _e(
        "ray-address-malformed",
        "--engine",
        "ray",
        "--ray-address",
        "no port",
        fix=("--ray-address", "HOST:PORT"),
    ),  # fmt: skip
    _e(
        "ray-address-nobody-there",
        "--engine",
        "ray",
        "--ray-address",
        "127.0.0.1:1",
        fix=("--ray-address", "ray start --head"),
    ),  # fmt: skip
    _e("error-preset-unknown", "--error-preset", "foo", fix=("--error-preset",)),
    _e("backend-unknown", "--backend", "magic", fix=("--backend",)),
    # sweep: grid specs
    _w("grid-missing", fix=("--grid",)),
    _w("grid-empty-values", "--grid", "noise=", fix=("name=v1,v2",)),
    _w("grid-text-values", "--grid", "noise=a,b", fix=("name=v1,v2",)),
    _w("grid-no-equals", "--grid", "noise", fix=("name=v1,v2",)),
    _w("grid-no-name", "--grid", "=0.1", fix=("name=v1,v2",)),
    _w("grid-unknown-axis", "--grid", "colour=1,2", fix=("unknown grid axis", "noise")),
    _w("grid-axis-twice", "--grid", "noise=0.1", "noise=0.2", fix=("twice",)),
    _w("grid-axis-and-its-field", "--grid", "noise=0.1", "noise_sigma_m=0.2", fix=("twice",)),
    _w("grid-value-twice", "--grid", "noise=0.1,0.1", fix=("distinct",)),
    _w("grid-negative-noise", "--grid", "noise=-1", fix=("--grid noise=-1", "0 <= x <= 10")),
    _w("grid-nan", "--grid", "noise=nan", fix=("--grid noise=nan", "finite")),
    _w("grid-inf", "--grid", "noise=inf", fix=("--grid", "finite")),
    _w("grid-1e308", "--grid", "noise=1e308", fix=("--grid", "0 <= x <= 10")),
    _w("grid-holes-2", "--grid", "holes=2", fix=("--grid holes=2", "hole_fraction")),
    _w("grid-scale-half", "--grid", "scale=0.5", fix=("--grid scale=0.5", "scale_error")),
    _w("grid-spacing-1mm", "--grid", "point_spacing_m=0.001", fix=("--grid", "0.02")),
    _w("grid-non-numeric-field", "--grid", "noise_mode=1", fix=("--grid", "noise_mode")),
    _w("grid-tuple-field", "--grid", "floater_offset_m=1", fix=("--grid", "number")),
    _w(
        "grid-too-steep-a-point",
        "--grid",
        "drift=0.5",
        "wavelength=10,1000",
        fix=("--grid point drift0.5_wavelength10", "steep"),
    ),  # fmt: skip
    _w(
        "grid-huge",
        "--grid",
        "noise=" + ",".join(f"{0.01 * i:g}" for i in range(1, 12)),
        "scale=" + ",".join(f"{0.001 * i:g}" for i in range(10)),
        "drift=" + ",".join(f"{0.01 * i:g}" for i in range(1, 11)),
        fix=("1100 points", "at most 1000"),
    ),  # fmt: skip
    _w(
        "route-waypoint-1e308",
        *G,
        "--route",
        "{tmp}/r.csv",
        setup=lambda t: (t / "r.csv").write_text("x,y\n0,0\n1e308,1e308\n"),
        fix=("waypoint 2", "outside the world"),
    ),
    _w(
        "route-off-the-world",
        *G,
        "--route",
        "{tmp}/r.csv",
        setup=lambda t: (t / "r.csv").write_text("x,y\n5000,5000\n5100,5000\n"),
        fix=("waypoint 1", "terrain spans"),
    ),
    # sweep: the other options
    _w("repeats-zero", *G, "--repeats", "0", fix=("--repeats",)),
    _w("workers-zero", *G, "--workers", "0", fix=("--workers",)),
    _w("threshold-zero", *G, "--threshold", "0", fix=("--threshold",)),
    _w("threshold-1e308", *G, "--threshold", "1e308", fix=("--threshold", "10 m")),
    _w("threshold-axis-not-in-grid", *G, "--threshold-axis", "scale", fix=("--threshold-axis",)),
    _w("route-missing", *G, "--route", "{tmp}/nosuch.csv", fix=("does not exist",)),
    _w("route-garbage", *G, "--route", "{file}", fix=("x,y",)),
    _w("preset-unknown", *G, "--preset", "moon", fix=("moon", "parking")),
    _w("lidar-unknown", *G, "--lidar", "vlp-16", fix=("--lidar",)),
    _w("route-length-1e308", *G, "--route-length", "1e308", fix=("--route-length",)),
    _w("seed-runs-past-the-end", *G, "--seed", "4294967295", fix=("--seed",)),
    Case("sweep-out-is-a-file", ("sweep", "--out", "{file}", *G), fix=("is a file",)),
    Case("sweep-out-empty", ("sweep", "--out", "", *G), fix=("empty path",)),
    Case(
        "sweep-out-is-the-site", ("sweep", "--out", "{site}", *G), fix=("no virtr sweep wrote",)
    ),  # fmt: skip
    _w("out-users-folder", *G, setup=_user_folder, fix=("no virtr sweep wrote",)),
    _w(
        "out-other-settings",
        *G,
        setup=_earlier("sweep"),
        fix=("other settings", "new --out"),
    ),  # fmt: skip
    # demo (its OUT, preset and small counts are in test_errors_evaluate.py)
    _m("repeats-huge", "--repeats", "1000000000", fix=("--repeats", "1000")),
    _m("workers-huge", "--workers", "1000000", fix=("--workers", "256")),
    _m("route-length-tiny", "--route-length", "1e-9", fix=("--route-length",)),
    _m("route-length-1e308", "--route-length", "1e308", fix=("--route-length",)),
    _m("lidar-unknown", "--lidar", "vlp-16", fix=("--lidar", "os1-128")),
    _m("seed-runs-past-the-end", "--seed", "4294967295", fix=("--seed",)),
    _m(
        "resume-other-settings",
        "--seed",
        "3",
        setup=_earlier("demo"),
        fix=("other settings (seed)",),
    ),  # fmt: skip
    _m(
        "fresh-never-deletes-a-users-folder",
        "--fresh",
        setup=_user_folder,
        fix=("--fresh would delete them",),
    ),  # fmt: skip
]


@pytest.fixture(scope="module")
def where(tmp_path_factory):
    return places(tmp_path_factory)


@pytest.mark.parametrize("case", CASES, ids=lambda c: c.id)
def test_experiment_sweep_demo_refuse(case, where, tmp_path, capsys):
    run_case(case, where, tmp_path / "case", capsys)


@pytest.mark.parametrize(
    "argv",
    [E, (*W, *G), M],
    ids=["experiment", "sweep", "demo"],
)
def test_read_only_out_is_refused_first(argv, where, tmp_path, capsys, monkeypatch):
    ro = str(tmp_path / "case")
    read_only_below(monkeypatch, ro)
    run_case(Case("read-only", argv, fix=("cannot write", "--out")), where, tmp_path / "case",
             capsys)  # fmt: skip


def test_resume_with_the_same_settings_is_allowed(tmp_path):
    """What the runner wrote for these options passes (other --workers too); one changed
    option does not."""
    from virtr.cli.experiment_cmd import check_resumable_out, experiment_config
    from virtr.cli.main import build_parser
    from virtr.core.config import config_to_dict
    from virtr.core.errors import DataError
    from virtr.io.atomic import write_json

    out = tmp_path / "e"
    args = build_parser().parse_args(["experiment", "--out", str(out), "--workers", "2"])
    cfg = experiment_config(args, ("parking",), (2,))
    out.mkdir()
    write_json(out / "experiment_config.json", config_to_dict(cfg))
    (out / "parking").mkdir()  # a stage's folder beside it
    again = build_parser().parse_args(["experiment", "--out", str(out), "--workers", "7"])
    new = config_to_dict(experiment_config(again, ("parking",), (2,)))
    assert check_resumable_out(out, "experiment_config.json", new, "experiment") == out
    other = build_parser().parse_args(["experiment", "--out", str(out), "--seed", "1"])
    changed = config_to_dict(experiment_config(other, ("parking",), (2,)))
    with pytest.raises(DataError, match=r"other settings \(seed\)"):
        check_resumable_out(out, "experiment_config.json", changed, "experiment")


def test_a_preset_refitted_under_its_name_is_not_resumed(tmp_path):
    # the same --error-preset name, but the maps were made with the preset's earlier values
    from virtr.cli.experiment_cmd import check_resumable_out, experiment_config
    from virtr.cli.main import build_parser
    from virtr.core.errors import DataError
    from virtr.experiment.runner import experiment_settings
    from virtr.io.atomic import write_json

    out = tmp_path / "d"
    args = build_parser().parse_args(["demo", "--out", str(out)])
    cfg = experiment_config(args, ("parking",), (2,))
    out.mkdir()
    earlier = experiment_settings(cfg)
    earlier["error_preset_values"]["drift_amplitude_m"] = 0.27
    write_json(out / "experiment_config.json", earlier)
    with pytest.raises(DataError, match=r"other settings \(error_preset_values\)"):
        check_resumable_out(out, "experiment_config.json", experiment_settings(cfg), "demo")
    write_json(out / "experiment_config.json", experiment_settings(cfg))
    assert check_resumable_out(out, "experiment_config.json", experiment_settings(cfg), "demo")
