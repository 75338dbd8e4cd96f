"""The messages between the page and the teach session (JSON text over a WebSocket).

Page -> server (anything else is rejected with an ``error`` reply; the session lives on)::

    {"type": "cmd", "v": 0.8, "w": -0.2}        stick / keys, each in [-1, 1] (+v forward,
                                                 +w turn left), scaled by DriveConfig limits
    {"type": "record", "action": "start", "route": "r1"}
                                                 start | pause | resume | undo | discard;
                                                 ``route`` (start only) names the draft
    {"type": "save", "route": "r1", "force": false, "overwrite": false}
    {"type": "reset"}                            robot back to the start pose (not while a
                                                 recording holds samples)
    {"type": "ping", "t": 123.4}                 answered by {"type": "pong", "t": 123.4}

Server -> page: ``state`` (robot and HUD, streamed), ``path`` (the recorded route, after
each change), ``saved``, ``event`` and ``error`` (see :mod:`virtr.ui.session`).

Example:
    >>> parse_message('{"type": "cmd", "v": 1, "w": -0.5}', 4096)
    Command(v=1.0, w=-0.5)
    >>> parse_message('{"type": "save", "route": "../etc"}', 4096)
    Traceback (most recent call last):
    ...
    virtr.ui.protocol.ProtocolError: route name '../etc' must be letters, digits, '.', '_' or '-'
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass

from virtr.core.errors import InputError

RECORD_ACTIONS = ("start", "pause", "resume", "undo", "discard")


class ProtocolError(InputError):
    """A message from the page is malformed, too large or not allowed; it is dropped."""


@dataclass(frozen=True)
class Command:
    """Pilot input: ``v`` forward and ``w`` turn-left, each in [-1, 1] of the limits."""

    v: float
    w: float


@dataclass(frozen=True)
class Record:
    """A recording action, one of :data:`RECORD_ACTIONS`."""

    action: str
    route: str | None = None


@dataclass(frozen=True)
class Save:
    """Save the recording as route ``route`` (``SITE/routes/<route>``)."""

    route: str
    force: bool = False
    overwrite: bool = False


@dataclass(frozen=True)
class Reset:
    """Put the robot back on the start pose."""


@dataclass(frozen=True)
class Ping:
    """Round-trip probe; ``t`` is echoed."""

    t: float


Message = Command | Record | Save | Reset | Ping

_FIELDS = {
    "cmd": {"v", "w"},
    "record": {"action", "route"},
    "save": {"route", "force", "overwrite"},
    "reset": set(),
    "ping": {"t"},
}


def _unit(d: dict, key: str) -> float:
    x = d.get(key)
    if isinstance(x, bool) or not isinstance(x, int | float) or not math.isfinite(x):
        raise ProtocolError(f"'{key}' must be a finite number in [-1, 1], got {x!r}")
    if abs(x) > 1.0:
        raise ProtocolError(f"'{key}' = {x} is outside [-1, 1]")
    return float(x)


def _flag(d: dict, key: str) -> bool:
    x = d.get(key, False)
    if not isinstance(x, bool):
        raise ProtocolError(f"'{key}' must be true or false, got {x!r}")
    return x


def _route_name(name: object) -> str:
    from virtr.teach.pilot import route_dir

    if not isinstance(name, str) or len(name) > 128:
        raise ProtocolError("'route' must be a name of at most 128 characters")
    try:
        route_dir(".", name)
    except InputError as exc:
        raise ProtocolError(str(exc)) from None
    return name


def parse_message(text: str | bytes, max_bytes: int) -> Message:
    """Decode and validate one page message.

    Args:
        text: the WebSocket payload (text frames; bytes are decoded as UTF-8).
        max_bytes: largest accepted payload, bytes.

    Raises:
        ProtocolError: too large, not JSON, not an object, unknown type, unknown or missing
            fields, values out of range, or a route name that is not a plain file name.
    """
    size = len(text.encode("utf-8") if isinstance(text, str) else text)
    if size > max_bytes:
        raise ProtocolError(f"message of {size} bytes exceeds the limit of {max_bytes} bytes")
    try:
        d = json.loads(text)
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise ProtocolError(f"message is not JSON: {exc}") from None
    if not isinstance(d, dict) or not isinstance(d.get("type"), str):
        raise ProtocolError('a message must be a JSON object with a string "type"')
    kind = d["type"]
    if kind not in _FIELDS:
        raise ProtocolError(f"unknown message type {kind!r}; expected one of {sorted(_FIELDS)}")
    extra = set(d) - _FIELDS[kind] - {"type"}
    if extra:
        raise ProtocolError(f"unknown field(s) {sorted(extra)} in a {kind!r} message")
    if kind == "cmd":
        return Command(_unit(d, "v"), _unit(d, "w"))
    if kind == "record":
        action = d.get("action")
        if action not in RECORD_ACTIONS:
            raise ProtocolError(f"record action {action!r} must be one of {RECORD_ACTIONS}")
        route = d.get("route")
        if route is not None:
            _route_name(route)
        return Record(action, route)
    if kind == "save":
        name = _route_name(d.get("route"))
        return Save(name, _flag(d, "force"), _flag(d, "overwrite"))
    if kind == "ping":
        t = d.get("t")
        if isinstance(t, bool) or not isinstance(t, int | float) or not math.isfinite(t):
            raise ProtocolError("'t' of a ping must be a finite number")
        return Ping(float(t))
    return Reset()


class RateLimiter:
    """Token bucket: ``rate_per_s`` sustained, ``burst`` at once; :meth:`allow` per message.

    Example:
        >>> rl = RateLimiter(10.0, 2)
        >>> [rl.allow(0.0), rl.allow(0.0), rl.allow(0.0), rl.allow(0.1)]
        [True, True, False, True]
    """

    def __init__(self, rate_per_s: float, burst: int) -> None:
        self.rate_per_s = float(rate_per_s)
        self.burst = float(burst)
        self._tokens = float(burst)
        self._t: float | None = None

    def allow(self, now_s: float) -> bool:
        """Take a token at time ``now_s`` (seconds, monotonic); False when the bucket is empty."""
        if self._t is not None:
            self._tokens = min(self.burst, self._tokens + (now_s - self._t) * self.rate_per_s)
        self._t = now_s
        if self._tokens >= 1.0:
            self._tokens -= 1.0
            return True
        return False
