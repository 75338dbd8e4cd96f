"""virtr: Virtual Teach and Repeat in Python.

A ground robot repeats a route taught only in a simulator, over a map reconstructed from drone
photographs, by matching live LiDAR scans against point-cloud submaps of that reconstruction.
"""

__version__ = "0.1.0"
