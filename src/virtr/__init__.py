"""virtr: Virtual Teach and Repeat in Python.

A ground robot repeats a route taught only in a simulator, over a map reconstructed from drone
photographs, by matching live LiDAR scans against point-cloud submaps of that reconstruction.
"""

import os

# Idle OpenMP workers (small_gicp, Open3D) sleep instead of spinning. The twin casts its LiDAR
# in a child process while the estimator runs, and spinning workers would take that core
# (a repeat runs ~1.4x slower with the default policy on 2 cores). It is read when the OpenMP
# runtime loads, so it applies when virtr is imported first; a value set by the user wins.
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

__version__ = "0.1.0"
