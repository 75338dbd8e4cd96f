"""Configuration of the interactive teach app: the driving session and the web server."""

from __future__ import annotations

import ipaddress
import math
from dataclasses import dataclass, field

from virtr.core.errors import ConfigError
from virtr.teach.traversability import TraversabilityConfig


@dataclass(frozen=True)
class DriveConfig:
    """How the simulated Warthog is piloted and recorded in a browser session."""

    physics_rate_hz: float = 100.0
    """Rate of the fixed-step control/physics loop, Hz; 1 / rate must be a whole number of
    MuJoCo steps (2 ms) and a whole fraction of the recording period."""
    record_rate_hz: float = 20.0
    """Rate at which base_link's pose is recorded into the teach path, Hz (the paper's 20)."""
    stream_rate_hz: float = 50.0
    """Rate at which the robot state is sent to the page, Hz (>= 30)."""
    max_speed_mps: float = 1.5
    """Forward speed of a full stick / held key, m/s (the VT&R3 controller's limit)."""
    max_omega_radps: float = 0.8
    """Yaw rate of a full stick / held key, rad/s (+ = left)."""
    max_accel_mps2: float = 1.0
    """Slew limit of the speed command, m/s^2 (a pilot does not floor it)."""
    max_alpha_radps2: float = 2.0
    """Slew limit of the yaw-rate command, rad/s^2."""
    command_timeout_s: float = 0.5
    """Dead man: without a command for this long the robot is told to stop, seconds."""
    probe_rate_hz: float = 10.0
    """Rate of the live slope / clearance / ruler probe under the robot, Hz."""
    ruler_range_m: float = 6.0
    """The HUD's ruler shows the nearest mark within this distance of the tyre, metres."""
    min_save_samples: int = 10
    """Fewest recorded samples a saved route may have."""
    max_samples: int = 20 * 3600 * 4
    """Most samples one recording may hold (4 h at 20 Hz); recording pauses when full."""
    seed: int = 0
    """Seed of the physics (recorded in the route's provenance)."""
    traversability: TraversabilityConfig = field(default_factory=TraversabilityConfig)
    """Limits of the live warnings and of the check every saved route passes."""

    def __post_init__(self) -> None:
        for f in ("physics_rate_hz", "record_rate_hz", "stream_rate_hz", "max_speed_mps",
                  "max_omega_radps", "max_accel_mps2", "max_alpha_radps2",
                  "command_timeout_s", "probe_rate_hz", "ruler_range_m"):  # fmt: skip
            v = getattr(self, f)
            if not (math.isfinite(v) and v > 0):
                raise ConfigError(f"DriveConfig.{f} must be finite and > 0, got {v}")
        for f in ("record_rate_hz", "stream_rate_hz", "probe_rate_hz"):
            ratio = self.physics_rate_hz / getattr(self, f)
            if abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
                raise ConfigError(
                    f"DriveConfig.{f} = {getattr(self, f)} must divide physics_rate_hz = "
                    f"{self.physics_rate_hz} (e.g. physics 100 Hz, record 20, stream 50)"
                )
        if self.min_save_samples < 2 or self.max_samples <= self.min_save_samples:
            raise ConfigError("DriveConfig needs 2 <= min_save_samples < max_samples")

    @property
    def dt_s(self) -> float:
        """Period of the physics loop, seconds."""
        return 1.0 / self.physics_rate_hz

    def every(self, rate_hz: float) -> int:
        """Physics ticks per period of ``rate_hz``."""
        return int(round(self.physics_rate_hz / rate_hz))


def is_loopback(host: str) -> bool:
    """True for ``localhost`` and any address in 127.0.0.0/8 or ::1."""
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


@dataclass(frozen=True)
class ServerConfig:
    """Where the app listens and how it bounds what a browser may send."""

    host: str = "127.0.0.1"
    """Address to bind; anything but loopback needs ``allow_remote`` and a ``token``."""
    port: int = 8765
    """TCP port (0 = any free port)."""
    allow_remote: bool = False
    """Explicitly allow binding a non-loopback address (the robot's pilot on another machine)."""
    token: str | None = None
    """Shared secret the page must present (``?token=``); required when not on loopback."""
    max_message_bytes: int = 4096
    """Largest accepted WebSocket message, bytes; larger ones are rejected (the session
    lives on). The transport closes the socket above 16 x this."""
    max_messages_per_s: float = 60.0
    """Sustained message rate allowed per connection, 1/s (token bucket)."""
    message_burst: int = 30
    """Messages a connection may send at once above the sustained rate."""
    display_max_triangles: int = 300_000
    """Meshes with more triangles are decimated for display (quadric decimation)."""

    def __post_init__(self) -> None:
        if not 0 <= self.port <= 65535:
            raise ConfigError(f"ServerConfig.port must be in 0..65535, got {self.port}")
        if not is_loopback(self.host):
            if not self.allow_remote:
                raise ConfigError(
                    f"refusing to bind {self.host!r}: the app binds 127.0.0.1 by default; pass "
                    "--allow-remote (and a --token) to serve other machines"
                )
            if not self.token or len(self.token) < 16:
                raise ConfigError(
                    f"binding {self.host!r} needs a token of at least 16 characters (--token); "
                    "the page then opens as http://HOST:PORT/?token=TOKEN"
                )
        if self.token is not None and not self.token.isprintable():
            raise ConfigError("ServerConfig.token must be printable text")
        if self.max_message_bytes < 256 or self.max_messages_per_s <= 0 or self.message_burst < 1:
            raise ConfigError(
                "ServerConfig needs max_message_bytes >= 256, max_messages_per_s > 0, burst >= 1"
            )
        if self.display_max_triangles < 1000:
            raise ConfigError("ServerConfig.display_max_triangles must be >= 1000")
