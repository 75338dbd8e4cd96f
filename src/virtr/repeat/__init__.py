"""The repeat: the closed loop in the twin (sensor -> localize -> control -> actuation) and
teach-and-repeat replays of recorded real scans. Heavy modules are imported on use."""

RECORD_MAP_VOXEL_M = 0.2
"""Voxel of a run's recorded metric map (``--record-map``, ``RepeatConfig.record_map_voxel_m``),
metres: fine enough for the field fit of a reconstruction with ~0.1 m noise
(:mod:`virtr.correct`). Here, not in :mod:`virtr.repeat.record`, so the CLI reads it without
importing numpy."""
