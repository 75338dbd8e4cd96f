"""Named procedural world presets and the one-call entry point :func:`build_world`.

Example:
    >>> from virtr.world.presets import PRESETS, build_scene
    >>> sorted(PRESETS)
    ['campus', 'dome', 'grassy', 'parking']
    >>> round(build_scene("grassy").route_xy_m.shape[1])
    2
"""

from __future__ import annotations

from collections.abc import Callable

from virtr.core.errors import ConfigError
from virtr.world.builder import WorldConfig, build_from_scene
from virtr.world.model import World
from virtr.world.presets import campus, dome, grassy, parking
from virtr.world.scene import SceneDescription

PRESETS: dict[str, Callable[[int], SceneDescription]] = {
    "parking": parking.scene,
    "dome": dome.scene,
    "campus": campus.scene,
    "grassy": grassy.scene,
}
"""Preset name -> function(seed) returning its scene description."""


def build_scene(preset: str, seed: int = 0) -> SceneDescription:
    """The scene description of a preset (no mesh yet; cheap).

    Raises:
        ConfigError: unknown preset name (the message lists the valid ones).
    """
    fn = PRESETS.get(preset)
    if fn is None:
        raise ConfigError(f"unknown world preset {preset!r}; valid presets: {sorted(PRESETS)}")
    return fn(int(seed))


def build_world(preset: str, seed: int = 0, config: WorldConfig | None = None) -> World:
    """Generate the ground-truth world of a preset, deterministically from ``seed``.

    Args:
        preset: one of :data:`PRESETS` (``parking``, ``dome``, ``campus``, ``grassy``).
        seed: seed of all randomness (car occupancy, trees, textures, snow patches).
        config: mesh / heightfield resolution; defaults to :class:`WorldConfig()`.

    Raises:
        ConfigError: unknown preset or invalid config.
    """
    return build_from_scene(build_scene(preset, seed), config)
