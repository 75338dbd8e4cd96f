"""Wheel odometry as the estimator's motion prior: a short history of the base's odometry.

The robot's base publishes its wheel odometry (``T_wodom_base``: planar, in its own odom
frame, ~50 Hz). The LiDAR odometry uses only its *increments*: the motion of base_link between
two times, ``T_wodom_base(t_a)^-1 @ T_wodom_base(t_b)``, interpolated between samples. No
truth: these are the robot's own wheel readings.

Example:
    >>> import numpy as np
    >>> from virtr.core import se3
    >>> track = WheelTrack()
    >>> for k in range(11):  # 1 m/s straight, 10 Hz samples
    ...     track.add(k * 100_000_000, se3.pose_from_xyz_yaw(0.1 * k, 0.0, 0.0, 0.0))
    >>> T = track.relative(150_000_000, 650_000_000)
    >>> bool(track.covers(150_000_000, 650_000_000)), round(float(T[0, 3]), 3)
    (True, 0.5)
"""

from __future__ import annotations

import bisect

import numpy as np

from virtr.core import se3
from virtr.core.errors import InputError


class WheelTrack:
    """The last ``keep_s`` seconds of wheel-odometry poses, queried by time.

    Args:
        keep_s: history kept, seconds (the longest span a prediction may bridge).
    """

    def __init__(self, keep_s: float = 60.0) -> None:
        self.keep_ns = int(keep_s * 1e9)
        self._t: list[int] = []
        self._T: list[np.ndarray] = []

    def __len__(self) -> int:
        return len(self._t)

    @property
    def last_stamp_ns(self) -> int | None:
        """Stamp of the newest sample, ns (None: no sample yet)."""
        return self._t[-1] if self._t else None

    def add(self, stamp_ns: int, T_wodom_base: np.ndarray) -> None:
        """Append one sample (stamps must increase; older than ``keep_s`` is dropped).

        Raises:
            InputError: a stamp not after the previous one, or a pose that is not (4, 4) finite.
        """
        stamp = int(stamp_ns)
        if self._t and stamp <= self._t[-1]:
            raise InputError(
                f"wheel odometry stamp {stamp} ns is not after the previous ({self._t[-1]} ns)"
            )
        T = np.asarray(T_wodom_base, dtype=np.float64)
        if T.shape != (4, 4) or not np.all(np.isfinite(T)):
            raise InputError("a wheel odometry pose must be a finite (4, 4) matrix")
        self._t.append(stamp)
        self._T.append(T)
        if stamp - self._t[0] > self.keep_ns + self.keep_ns // 4:  # trim in batches
            cut = bisect.bisect_left(self._t, stamp - self.keep_ns)
            del self._t[:cut], self._T[:cut]

    def covers(self, *stamps_ns: int) -> bool:
        """All stamps lie within the history (no extrapolation needed)."""
        if len(self._t) < 2:
            return False
        return all(self._t[0] <= int(s) <= self._t[-1] for s in stamps_ns)

    def pose_at(self, stamp_ns: int) -> np.ndarray:
        """(4, 4) ``T_wodom_base`` at a stamp inside the history (geodesic interpolation).

        Raises:
            InputError: the stamp is outside the history (check :meth:`covers`).
        """
        s = int(stamp_ns)
        if not self.covers(s):
            raise InputError(f"stamp {s} ns outside the wheel odometry history")
        i = bisect.bisect_left(self._t, s)
        if self._t[i] == s:
            return self._T[i].copy()
        t0, t1 = self._t[i - 1], self._t[i]
        return se3.interpolate(self._T[i - 1], self._T[i], (s - t0) / (t1 - t0))

    def relative(self, from_ns: int, to_ns: int) -> np.ndarray:
        """(4, 4) motion of base_link from ``from_ns`` to ``to_ns``: pose(to) in base(from)."""
        return se3.relative(self.pose_at(from_ns), self.pose_at(to_ns))
