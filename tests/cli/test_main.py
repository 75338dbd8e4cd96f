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
        (["demo", "--help"], ["--distance", "metres"]),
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
    assert err.startswith("virtr sim: error:")
    assert len(err.strip().splitlines()) == 1
    assert "virtr world" in err
    assert not (tmp_path / "b").exists()


def test_bad_number_is_rejected_by_the_parser(tmp_path, capsys):
    with pytest.raises(SystemExit) as e:
        main(["sim", "drive", "--site", ".", "--out", "b", "--speed", "-1"])
    assert e.value.code == 2
    assert "must be a finite number > 0" in capsys.readouterr().err
