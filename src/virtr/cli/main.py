"""Entry point of the ``virtr`` command."""

from __future__ import annotations

import argparse
import errno
import os
import sqlite3
import sys
import traceback
from typing import NoReturn

from virtr import __version__
from virtr.core.errors import VirtrError

EXIT_USER_ERROR = 2


class _Parser(argparse.ArgumentParser):
    """An ArgumentParser whose usage errors are one line: what is wrong, and where the help is
    (the full usage of a command is dozens of lines, which buries the message)."""

    def error(self, message: str) -> NoReturn:
        print(f"{self.prog}: error: {message}; see `{self.prog} --help`", file=sys.stderr)
        raise _UsageError


class _UsageError(Exception):
    """A command line argparse refused (already reported); main returns EXIT_USER_ERROR."""


def build_parser() -> argparse.ArgumentParser:
    """The full argument parser with one subcommand per pipeline stage."""
    from virtr.cli import (
        correct_cmd,
        demo_cmd,
        evaluate_cmd,
        experiment_cmd,
        export_cmd,
        forecast_cmd,
        map_cmd,
        reconstruct_cmd,
        repeat_cmd,
        replay_cmd,
        robot_cmd,
        sim_cmd,
        survey_cmd,
        sweep_cmd,
        teach_cmd,
        teach_drive_cmd,
        world_cmd,
    )

    parser = _Parser(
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
    correct_cmd.register(sub)
    robot_cmd.register(sub)
    replay_cmd.register(sub)
    evaluate_cmd.register(sub)
    export_cmd.register(sub)
    experiment_cmd.register(sub)
    sweep_cmd.register(sub)
    demo_cmd.register(sub)
    _harden(parser)
    return parser


def _harden(parser: argparse.ArgumentParser) -> None:
    """CLI-wide rules for every command, old and new: a plain ``float`` option takes only
    finite numbers, and a ``--seed`` of type ``int`` only seeds (0..2**32-1)."""
    from virtr.cli.common import finite_float, seed_int

    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for p in dict.fromkeys(action.choices.values()):  # aliases share a parser
                _harden(p)
        elif action.type is float:
            action.type = finite_float
        elif action.type is int and action.dest == "seed":
            action.type = seed_int


EXIT_INTERNAL_ERROR = 1
EXIT_BROKEN_PIPE = 141
"""128 + SIGPIPE: what a shell reports for a program whose reader (``| head``) went away."""

DEBUG_ENV = "VIRTR_DEBUG"
"""Set to 1 to see the Python traceback of an internal error (and of OS and database errors)."""

_OS_FIXES = {
    errno.EACCES: "choose a location you may write to, or fix its permissions",
    errno.EPERM: "choose a location you may write to, or fix its permissions",
    errno.EROFS: "the file system is read-only; choose a writable location",
    errno.ENOSPC: "the disk is full; free space or choose another location",
    errno.EDQUOT: "the disk quota is exhausted; free space or choose another location",
    errno.ENOENT: "check that the path exists (and was not moved or deleted meanwhile)",
    errno.ENOTDIR: "a file is in the way where a folder is expected; give another path",
    errno.EISDIR: "a folder is in the way where a file is expected; give another path",
    errno.EEXIST: "something is already at that path; give another path",
    errno.EADDRINUSE: "that port is in use; give another port or stop the program using it",
    errno.EMFILE: "too many open files; raise the limit (ulimit -n) or close other programs",
    errno.EIO: "an input/output error on the disk; check the drive and copy the data off it",
    errno.ENAMETOOLONG: "a file or folder name is too long; give a shorter path",
    errno.ELOOP: "the path has a symbolic-link loop; fix the links or give another path",
    errno.EXDEV: "cannot move across file systems; give a folder on the same disk",
}


def os_error_line(exc: OSError) -> str:
    """One line for an OSError: what failed, on which path, and what to do about it."""
    what = exc.strerror or exc.__class__.__name__
    paths = [p for p in (exc.filename, exc.filename2) if p is not None]
    where = (" " + " -> ".join(str(p) for p in paths)) if paths else ""
    fix = _OS_FIXES.get(exc.errno or -1, "check the path and try again")
    return f"{what}:{where}; {fix}"


def _quiet_broken_pipe() -> int:
    """The Python docs' recipe for SIGPIPE: point stdout at devnull so the exit flush is quiet."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError, AttributeError):  # stdout without a descriptor (captured)
        pass
    return EXIT_BROKEN_PIPE


def _debug() -> bool:
    return os.environ.get(DEBUG_ENV, "") not in ("", "0")


def main(argv: list[str] | None = None) -> int:
    """Run the command line; returns the exit code.

    0 ok; 2 bad input, a refused or failed stage, or an OS/database/memory error (one line
    that names the path and the fix); 1 an unexpected internal error (one line with a hint to
    report it; the traceback only with VIRTR_DEBUG=1); 130 interrupted; 141 stdout closed by
    its reader (``virtr route show ... | head``), quietly.
    """
    name = "virtr"
    try:
        args, extra = build_parser().parse_known_args(argv)
        nested = [str(v) for k, v in vars(args).items() if k.endswith("_command") and v]
        name = " ".join(["virtr", args.command, *nested])  # e.g. "virtr route export"
        if extra:  # reported with the subcommand whose options they missed
            print(
                f"{name}: error: unrecognized arguments: {' '.join(extra)}; see `{name} --help`",
                file=sys.stderr,
            )
            return EXIT_USER_ERROR
        code = int(args.func(args) or 0)
        sys.stdout.flush()  # a closed pipe shows here, not in the interpreter's exit flush
        return code
    except BrokenPipeError:  # `virtr route show ... | head`, `virtr --help | head`
        return _quiet_broken_pipe()
    except _UsageError:
        return EXIT_USER_ERROR
    except VirtrError as exc:
        print(f"{name}: error: {exc}", file=sys.stderr)
        return EXIT_USER_ERROR
    except KeyboardInterrupt:
        print(
            "virtr: interrupted; outputs already written are complete, others not written",
            file=sys.stderr,
        )
        return 130
    except OSError as exc:
        _traceback_if_debug()
        print(f"{name}: error: {os_error_line(exc)}", file=sys.stderr)
        return EXIT_USER_ERROR
    except sqlite3.DatabaseError as exc:
        _traceback_if_debug()
        print(
            f"{name}: error: a database file is unreadable or corrupt ({exc}); rebuild it "
            "(a route's graph.sqlite: `virtr map --site SITE --route ROUTE`)",
            file=sys.stderr,
        )
        return EXIT_USER_ERROR
    except MemoryError:
        _traceback_if_debug()
        print(
            f"{name}: error: out of memory; ask for less (a smaller area or radius, a coarser "
            "voxel or spacing) or use a machine with more memory",
            file=sys.stderr,
        )
        return EXIT_USER_ERROR
    except Exception as exc:  # noqa: BLE001 - the last line of defence: never a bare traceback
        _traceback_if_debug()
        hint = "" if _debug() else f"; set {DEBUG_ENV}=1 to see the traceback"
        print(
            f"{name}: internal error: {type(exc).__name__}: {exc}. This is a bug in virtr: "
            f"please report it with the command line{hint}",
            file=sys.stderr,
        )
        return EXIT_INTERNAL_ERROR


def _traceback_if_debug() -> None:
    if _debug():
        traceback.print_exc()


if __name__ == "__main__":
    sys.exit(main())
