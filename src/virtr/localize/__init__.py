"""localize: LiDAR preprocessing, registration engines and scan-to-map odometry.

The estimator side of virtr: it runs unchanged on a real robot, so it imports only
:mod:`virtr.core` (plus numpy, scipy and small_gicp) and never sees ground truth.

Modules (import them directly; this package imports nothing heavy):

- :mod:`virtr.localize.preprocess` raw sweep (lidar frame) -> deskewed, cropped, voxelised
  :class:`~virtr.localize.preprocess.Cloud` in base_link with normals and planarity
- :mod:`virtr.localize.registration` :func:`~virtr.localize.registration.register` a source
  cloud to a :class:`~virtr.localize.voxel_map.RegistrationTarget` (point-to-plane ICP, the
  paper's algorithm, or small_gicp's GICP / VGICP)
- :mod:`virtr.localize.voxel_map` maps to register against: :func:`make_target` (once per
  submap) and the odometry's local map (voxels with point lifetimes); both are re-exported by
  :mod:`virtr.localize.registration`
- :mod:`virtr.localize.odometry` :class:`~virtr.localize.odometry.LidarOdometry`, scan to local
  map with a constant-velocity prior
"""
