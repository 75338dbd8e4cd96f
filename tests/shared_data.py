"""Where the real data of ../shared/data lies: ``$VIRTR_SHARED_DATA``, else ``shared/data``
next to the checkout, else ``/work/shared/data`` (a checkout cloned elsewhere on this machine)."""

from __future__ import annotations

import os
from pathlib import Path


def shared_data_dir() -> Path:
    """The ``shared/data`` folder (it may not exist: tests that need it skip)."""
    env = os.environ.get("VIRTR_SHARED_DATA")
    if env:
        return Path(env)
    here = Path(__file__).resolve().parents[2] / "shared" / "data"
    return here if here.is_dir() else Path("/work/shared/data")


SHARED_DATA = shared_data_dir()
