"""Sensor faults injected into the scan stream, to test how a repeat copes.

A :class:`ScanFaults` rewrites scans by their index in the stream: some points become NaN/inf,
a scan arrives empty, a timestamp repeats or goes backwards, or the LiDAR is silent for a
while (the scan is dropped). :data:`NO_FAULTS` passes every scan through unchanged, so the
loop never tests a flag.

Example:
    >>> import numpy as np
    >>> from virtr.core.types import Scan
    >>> s = Scan(100, np.ones((4, 3), np.float32), np.zeros(4, np.float32),
    ...          np.zeros(4, np.uint16), np.zeros(4, np.float32))
    >>> f = ScanFaults(empty=(0,), silent=(1, 2))
    >>> f.apply(s).num_points, f.apply(s), f.apply(s), f.apply(s).num_points
    (0, None, None, 4)
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np

from virtr.core.types import Scan


@dataclass
class ScanFaults:
    """Faults by scan index (0 = the first scan of the stream).

    Attributes:
        nonfinite: indices whose scans get ``nonfinite_fraction`` of points set to NaN/inf.
        nonfinite_fraction: share of points corrupted in those scans.
        empty: indices delivered with no points.
        duplicate_stamp: indices delivered with the previous scan's timestamp.
        backwards_stamp: indices delivered 50 ms before the previous scan.
        silent: indices never delivered (the LiDAR is silent).
    """

    nonfinite: tuple[int, ...] = ()
    nonfinite_fraction: float = 0.05
    empty: tuple[int, ...] = ()
    duplicate_stamp: tuple[int, ...] = ()
    backwards_stamp: tuple[int, ...] = ()
    silent: tuple[int, ...] = ()
    _index: int = field(default=0, repr=False)
    _last_stamp: int | None = field(default=None, repr=False)

    def apply(self, scan: Scan) -> Scan | None:
        """The scan as delivered, or None when the LiDAR is silent."""
        k = self._index
        self._index += 1
        if k in self.silent:
            return None
        out = scan
        if k in self.nonfinite and scan.num_points:
            pts = np.array(scan.points_lidar_m, copy=True)
            rng = np.random.default_rng(k)
            bad = rng.random(len(pts)) < self.nonfinite_fraction
            pts[bad, rng.integers(0, 3)] = np.where(
                rng.random(int(bad.sum())) < 0.5, np.nan, np.inf
            )
            out = dataclasses.replace(out, points_lidar_m=pts)
        if k in self.empty:
            z = np.zeros(0, np.float32)
            out = Scan(scan.stamp_ns, np.zeros((0, 3), np.float32), z, z.astype(np.uint16), z)
        if self._last_stamp is not None:
            if k in self.duplicate_stamp:
                out = dataclasses.replace(out, stamp_ns=self._last_stamp)
            elif k in self.backwards_stamp:
                out = dataclasses.replace(out, stamp_ns=self._last_stamp - 50_000_000)
        self._last_stamp = out.stamp_ns
        return out


class _NoFaults(ScanFaults):
    def apply(self, scan: Scan) -> Scan | None:
        return scan


NO_FAULTS: ScanFaults = _NoFaults()
"""Passes every scan through unchanged."""
