"""Recording a taught route in segments: start, pause, resume, undo the last segment, discard.

A recording is a list of segments of base_link poses sampled at the recording rate; a segment
runs from ``start`` (or ``resume``) to ``pause``. The session freezes the simulation while
paused and, after ``undo``, puts the robot back on the last pose kept, so consecutive segments
join without a jump and the concatenation is one continuous path sampled at a fixed rate.

Example:
    >>> import numpy as np
    >>> from virtr.core import se3
    >>> rec = Recorder(max_samples=1000)
    >>> rec.start(se3.pose_from_xyz_yaw(0, 0, 0, 0))
    >>> ok = [rec.add(se3.pose_from_xyz_yaw(0.05 * k, 0, 0, 0)) for k in range(1, 5)]
    >>> rec.pause(); rec.resume()
    >>> ok = [rec.add(se3.pose_from_xyz_yaw(0.05 * k, 0, 0, 0)) for k in range(5, 8)]
    >>> rec.num_samples, rec.segment_sizes, round(rec.distance_m, 2)
    (8, [5, 3], 0.35)
    >>> rec.undo()[:3, 3].tolist(), rec.num_samples, rec.state
    ([0.2, 0.0, 0.0], 5, 'paused')
"""

from __future__ import annotations

import numpy as np

from virtr.core.errors import InputError
from virtr.core.types import TeachPath

IDLE, RECORDING, PAUSED = "idle", "recording", "paused"


class Recorder:
    """Segments of (4, 4) map-frame base_link poses recorded at a fixed rate.

    Args:
        max_samples: the recording refuses more samples than this (``add`` returns False).
    """

    def __init__(self, max_samples: int) -> None:
        self.max_samples = int(max_samples)
        self.state = IDLE
        self._segments: list[list[np.ndarray]] = []
        self._length_m: list[float] = []

    # ------------------------------------------------------------------------------ actions

    def start(self, T_map_base: np.ndarray) -> None:
        """Begin a new recording at pose ``T_map_base`` (its first sample).

        Raises:
            InputError: a recording is already under way (pause it, save or discard it).
        """
        if self.state != IDLE:
            raise InputError(f"cannot start: a recording is {self.state}; save or discard it")
        self._segments = [[np.array(T_map_base, dtype=np.float64)]]
        self._length_m = [0.0]
        self.state = RECORDING

    def add(self, T_map_base: np.ndarray) -> bool:
        """Append a sample while recording; False (nothing added) when not recording or full."""
        if self.state != RECORDING or self.num_samples >= self.max_samples:
            return False
        seg = self._segments[-1]
        prev = seg[-1] if seg else self._segments[-2][-1]
        T = np.array(T_map_base, dtype=np.float64)
        self._length_m[-1] += float(np.linalg.norm(T[:2, 3] - prev[:2, 3]))
        seg.append(T)
        return True

    def pause(self) -> None:
        """Stop recording, keeping every sample (the session freezes the robot)."""
        if self.state != RECORDING:
            raise InputError(f"cannot pause: the recording is {self.state}")
        self.state = PAUSED

    def resume(self) -> None:
        """Continue recording in a new segment from where the last one ended."""
        if self.state != PAUSED:
            raise InputError(f"cannot resume: the recording is {self.state}")
        self._segments.append([])
        self._length_m.append(0.0)
        self.state = RECORDING

    def undo(self) -> np.ndarray:
        """Drop the last segment (the one being recorded, or the last one paused).

        Returns:
            (4, 4) the pose the robot must be put back on: the last sample kept, or the first
            sample of the recording when nothing is left (the recording is then idle).

        Raises:
            InputError: nothing is recorded.
        """
        if self.state == IDLE:
            raise InputError("nothing to undo: no recording")
        first = self._segments[0][0]
        while True:  # drop the last segment, and empty ones before it
            self._segments.pop()
            self._length_m.pop()
            if not self._segments or self._segments[-1]:
                break
        if not self._segments:
            self.state = IDLE
            return first.copy()
        self.state = PAUSED
        return self._segments[-1][-1].copy()

    def load(self, T_map_base: np.ndarray) -> None:
        """Replace the recording by (N, 4, 4) poses as one paused segment (a draft resumed)."""
        P = np.asarray(T_map_base, dtype=np.float64)
        if P.ndim != 3 or P.shape[1:] != (4, 4) or len(P) < 1:
            raise InputError(f"a recording needs (N, 4, 4) poses, got {P.shape}")
        self._segments = [list(P)]
        self._length_m = [float(np.linalg.norm(np.diff(P[:, :2, 3], axis=0), axis=1).sum())]
        self.state = PAUSED

    def discard(self) -> None:
        """Forget the whole recording."""
        self._segments, self._length_m = [], []
        self.state = IDLE

    # --------------------------------------------------------------------------------- state

    @property
    def num_samples(self) -> int:
        """Samples recorded over all segments."""
        return sum(len(s) for s in self._segments)

    @property
    def segment_sizes(self) -> list[int]:
        """Samples in each segment, in order."""
        return [len(s) for s in self._segments]

    @property
    def distance_m(self) -> float:
        """Distance driven over the recording (xy arc length), metres."""
        return float(sum(self._length_m))

    def poses(self) -> np.ndarray:
        """(N, 4, 4) every recorded pose in order (N may be 0)."""
        flat = [T for s in self._segments for T in s]
        return np.stack(flat) if flat else np.zeros((0, 4, 4))

    def positions_m(self, every: int = 1) -> np.ndarray:
        """(K, 3) recorded map-frame positions, every ``every``-th sample plus the last one."""
        P = self.poses()
        if len(P) == 0:
            return np.zeros((0, 3))
        idx = np.unique(np.r_[np.arange(0, len(P), max(1, every)), len(P) - 1])
        return P[idx, :3, 3]

    def teach_path(self, rate_hz: float, start_stamp_ns: int = 0) -> TeachPath:
        """The recording as a teach path sampled every ``1 / rate_hz`` seconds.

        Raises:
            InputError: fewer than 2 samples.
        """
        P = self.poses()
        if len(P) < 2:
            raise InputError("the recording holds fewer than 2 samples; drive a little first")
        period = int(round(1e9 / rate_hz))
        return TeachPath(start_stamp_ns + period * np.arange(len(P), dtype=np.int64), P)
