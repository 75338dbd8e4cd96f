"""Simulated sensors of the digital twin: the spinning LiDAR model (Ouster OS1 family).

Example:
    >>> from virtr.sensors import LIDAR_PRESETS, lidar_preset
    >>> lidar_preset("os1-128-2048").num_columns
    2048
"""

from virtr.sensors.lidar import LidarModel, Trajectory
from virtr.sensors.lidar_config import LIDAR_PRESETS, LidarConfig, lidar_preset

__all__ = ["LIDAR_PRESETS", "LidarConfig", "LidarModel", "Trajectory", "lidar_preset"]
