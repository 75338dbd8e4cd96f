"""Shared helpers of the subcommands: summaries, argument types."""

from __future__ import annotations

import argparse
import platform
import sys
import time
from pathlib import Path
from typing import Any

from virtr import __version__
from virtr.io.atomic import write_json


def write_summary(folder: Path, command: str, figures: dict[str, Any], config: Any = None) -> Path:
    """Write ``folder/summary.json``: the command, its figures, the config used, provenance."""
    from virtr.core.config import config_to_dict

    data: dict[str, Any] = {
        "command": command,
        "argv": sys.argv[1:],
        "virtr_version": __version__,
        "python": platform.python_version(),
        "finished_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        "figures": figures,
    }
    if config is not None:
        data["config"] = config_to_dict(config)
    return write_json(Path(folder) / "summary.json", data)


def positive_float(text: str) -> float:
    """argparse type: a finite float > 0."""
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not (v > 0 and v < float("inf")):
        raise argparse.ArgumentTypeError(f"{text!r} must be a finite number > 0")
    return v


def non_negative_float(text: str) -> float:
    """argparse type: a finite float >= 0."""
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not (v >= 0 and v < float("inf")):
        raise argparse.ArgumentTypeError(f"{text!r} must be a finite number >= 0")
    return v
