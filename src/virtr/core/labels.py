"""Semantic labels of ground-truth world surfaces (used for evaluation only)."""

from enum import IntEnum


class SemanticLabel(IntEnum):
    """Per-triangle (and per-LiDAR-hit) class of a world surface; 0 means no hit / unknown."""

    UNKNOWN = 0
    GROUND = 1
    ROAD = 2
    BUILDING = 3
    CAR = 4
    VEGETATION = 5
    FENCE = 6
    POLE = 7
    MARKING = 8
    PEDESTRIAN = 9
    SNOW = 10
    CURB = 11

    @classmethod
    def names(cls) -> dict[int, str]:
        """Mapping from label value to lower-case name, for metadata files."""
        return {int(m): m.name.lower() for m in cls}
