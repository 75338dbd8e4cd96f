"""Interactive virtual teach in a browser: pilot the Warthog over the reconstruction.

``virtr teach drive --site SITE --route NAME`` serves a local page (three.js, shipped in
``static/vendor``) that renders the reconstruction's mesh with a chase camera and an
orthophoto minimap; the MuJoCo Warthog runs server-side at a fixed rate over the
RECONSTRUCTION's heightfield and routes are saved in the waypoint pilot's format.

Layers: :mod:`~virtr.ui.protocol` (messages), :mod:`~virtr.ui.recorder` (segments),
:mod:`~virtr.ui.probe` (HUD warnings, tyre ruler), :mod:`~virtr.ui.session` (the logic, no
transport), :mod:`~virtr.ui.saving`, :mod:`~virtr.ui.scene` (display mesh),
:mod:`~virtr.ui.server` (Starlette + uvicorn), :mod:`~virtr.ui.app` (assembly).
Importing the package is cheap; MuJoCo, Starlette and Open3D load only when used.
"""

from __future__ import annotations

import importlib
from typing import Any

_EXPORTS = {
    "DriveConfig": "virtr.ui.config",
    "ServerConfig": "virtr.ui.config",
    "TeachSession": "virtr.ui.session",
    "Recorder": "virtr.ui.recorder",
    "DriveApp": "virtr.ui.server",
    "build_drive_app": "virtr.ui.app",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    if name in _EXPORTS:
        return getattr(importlib.import_module(_EXPORTS[name]), name)
    raise AttributeError(f"module 'virtr.ui' has no attribute {name!r}")
