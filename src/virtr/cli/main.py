"""Entry point of the ``virtr`` command."""

from __future__ import annotations

import argparse
import sys

from virtr import __version__
from virtr.core.errors import VirtrError

EXIT_USER_ERROR = 2


def build_parser() -> argparse.ArgumentParser:
    """The full argument parser with one subcommand per pipeline stage."""
    from virtr.cli import (
        demo_cmd,
        evaluate_cmd,
        experiment_cmd,
        export_cmd,
        forecast_cmd,
        map_cmd,
        reconstruct_cmd,
        repeat_cmd,
        replay_cmd,
        sim_cmd,
        survey_cmd,
        teach_cmd,
        teach_drive_cmd,
        world_cmd,
    )

    parser = argparse.ArgumentParser(
        prog="virtr",
        description=(
            "Virtual Teach and Repeat: build a digital-twin world, drive it, and (in later "
            "stages) reconstruct, teach and repeat routes. Every command writes summary.json "
            "with its figures next to its outputs."
        ),
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    parser.add_argument("--version", action="version", version=f"virtr {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    world_cmd.register(sub)
    sim_cmd.register(sub)
    survey_cmd.register(sub)
    reconstruct_cmd.register(sub)
    teach_cmd.register(sub)
    teach_drive_cmd.register(sub)
    map_cmd.register(sub)
    forecast_cmd.register(sub)
    repeat_cmd.register(sub)
    replay_cmd.register(sub)
    evaluate_cmd.register(sub)
    export_cmd.register(sub)
    experiment_cmd.register(sub)
    demo_cmd.register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run the command line; returns the exit code (0 ok, 2 bad input or failed stage)."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except VirtrError as exc:
        print(f"virtr {args.command}: error: {exc}", file=sys.stderr)
        return EXIT_USER_ERROR
    except KeyboardInterrupt:
        print(
            "virtr: interrupted; outputs already written are complete, others not written",
            file=sys.stderr,
        )
        return 130


if __name__ == "__main__":
    sys.exit(main())
