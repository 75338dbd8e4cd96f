"""Presets and validation of LidarConfig."""

from __future__ import annotations

import pytest

from virtr.core.config import replace_checked
from virtr.core.errors import ConfigError
from virtr.sensors import LIDAR_PRESETS, LidarConfig, lidar_preset


@pytest.mark.parametrize(
    ("name", "beams", "columns"),
    [("os1-128", 128, 1024), ("os1-128-512", 128, 512), ("os1-128-2048", 128, 2048),
     ("os1-64", 64, 1024)],
)  # fmt: skip
def test_preset_shapes(name: str, beams: int, columns: int) -> None:
    cfg = lidar_preset(name)
    assert (cfg.num_beams, cfg.num_columns) == (beams, columns)
    assert cfg.num_rays == beams * columns
    assert (cfg.vertical_min_deg, cfg.vertical_max_deg) == (-22.5, 22.5)
    assert (cfg.min_range_m, cfg.max_range_m) == (0.8, 120.0)


def test_default_is_os1_128_at_10_hz() -> None:
    cfg = LidarConfig()
    assert cfg == LIDAR_PRESETS["os1-128"]
    assert cfg.period_s == pytest.approx(0.1)
    assert cfg.range_noise_std_m == 0.02


def test_unknown_preset_lists_valid_names() -> None:
    with pytest.raises(ConfigError, match="os1-128-2048") as err:
        lidar_preset("velodyne-hdl32")
    assert "os1-64" in str(err.value)


def test_presets_are_immutable() -> None:
    cfg = lidar_preset("os1-128")
    with pytest.raises(AttributeError):
        cfg.num_beams = 3  # type: ignore[misc]


@pytest.mark.parametrize(
    "change",
    [{"num_beams": 0}, {"min_range_m": 5.0, "max_range_m": 1.0}, {"range_noise_std_m": -1.0},
     {"rate_hz": 0.0}, {"base_dropout_prob": 1.5}, {"vertical_min_deg": 30.0}],
)  # fmt: skip
def test_invalid_config_raises(change: dict) -> None:
    with pytest.raises(ConfigError, match="invalid LidarConfig"):
        replace_checked(LidarConfig(), **change)


def test_without_noise_turns_everything_off() -> None:
    cfg = LidarConfig().without_noise()
    assert cfg.range_noise_std_m == 0.0 and cfg.intensity_noise_std == 0.0
    assert cfg.range_dropout_max_prob == 0.0 and cfg.base_dropout_prob == 0.0
    assert cfg.grazing_dropout_start_deg == 90.0
