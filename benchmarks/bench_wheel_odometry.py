"""Benchmark of the twin's wheel odometry: its drift per surface, and the cost of the fusion.

1. The MuJoCo Warthog drives on flat ground (a 40 m straight at 1 m/s; a 90 deg left turn
   at 0.6 m/s, 0.3 rad/s; a 360 deg circle) while :class:`WheelOdometryModel` reads its
   wheels; per surface (``paved``, the calibration surface, and ``ground``: grass) it prints
   the distance error (% of the distance) and the heading error (deg, and % of the turn).
2. What that means for dead reckoning: the lateral error a heading error of one turn gives
   after a following straight of 45 and 90 m (the grassy preset's legs).
3. Registration on a synthetic flat field (40 x 40 m, 2 cm undulations; map 1 cm and scan
   2 cm of noise; with noisier map normals x and y look observed): the plain
   point-to-plane ICP vs :func:`register_observed` (the degeneracy-aware update), median
   time over 5 runs, and how far each moves x, y, yaw from a prior.

Run: ``python benchmarks/bench_wheel_odometry.py`` (~1 min on 2 cores).
"""

from __future__ import annotations

import time

import numpy as np


def _drive(v_mps: float, w_radps: float, duration_s: float, surface: str, config) -> tuple:
    from virtr.core import se3
    from virtr.sensors.wheel_odometry import WheelOdometryModel
    from virtr.sim.physics import WarthogSim
    from virtr.world.model import Heightfield

    z = np.zeros((321, 321))
    sim = WarthogSim(Heightfield(np.array([-40.0, -40.0]), 0.25, z, z), seed=0)
    sim.reset(-30.0 if w_radps == 0 else 0.0, 0.0, 0.0)
    sim.step(v_mps, w_radps, 1.0)
    T0, wo = sim.T_map_base, WheelOdometryModel(config, seed=0)
    out = wo.update(0, sim.wheel_angles_rad, surface)
    yaw, prev, dist, p = 0.0, float(se3.yaw_of(T0)), 0.0, T0[:2, 3].copy()
    yaws_odo = [0.0]
    for k in range(1, int(round(duration_s * config.rate_hz)) + 1):
        sim.step(v_mps, w_radps, 1.0 / config.rate_hz)
        T = sim.T_map_base
        y = float(se3.yaw_of(T))
        yaw += (y - prev + np.pi) % (2 * np.pi) - np.pi
        prev = y
        dist += float(np.linalg.norm(T[:2, 3] - p))
        p = T[:2, 3].copy()
        out = wo.update(k * config.period_ns, sim.wheel_angles_rad, surface)
        yaws_odo.append(float(se3.yaw_of(out.T_odom_base)))
    yaw_odo = float(np.unwrap(yaws_odo)[-1])
    return dist, yaw, wo, out, yaw_odo


def drift_table() -> None:
    from virtr.sensors.wheel_odometry import WheelOdometryConfig

    cfg = WheelOdometryConfig()
    print("wheel odometry drift (flat ground, default WheelOdometryConfig):")
    for surface in ("paved", "ground"):
        dist, _, wo, out, _ = _drive(1.0, 0.0, 40.0, surface, cfg)
        d_odo = float(np.linalg.norm(out.T_odom_base[:2, 3]))
        err_pct = 100 * (d_odo / dist - 1)
        print(f"  {surface:6s} straight {dist:5.1f} m: distance error {err_pct:+.2f} %")
        for name, w, dur in (("90 deg turn", 0.3, 5.236), ("360 deg circle", 0.3, 20.94)):
            _, yaw, _, _, yaw_odo = _drive(0.6, w, dur, surface, cfg)
            err = np.degrees(yaw_odo - yaw)
            print(
                f"  {surface:6s} {name:14s}: true {np.degrees(yaw):6.1f} deg, heading error "
                f"{err:+.2f} deg ({100 * (yaw_odo / yaw - 1):+.2f} %)"
            )
            if name.startswith("90"):
                for leg in (45.0, 90.0):
                    print(
                        f"           -> lateral error after a {leg:.0f} m leg: "
                        f"{leg * np.tan(np.radians(abs(err))):.2f} m"
                    )


def registration_cost() -> None:
    from virtr.core import se3
    from virtr.localize.degeneracy import register_observed
    from virtr.localize.registration import RegistrationConfig, make_target, register

    rng = np.random.default_rng(0)

    def field(n: int, noise_m: float) -> np.ndarray:
        g = rng.uniform(-20, 20, (n, 2))
        z = 0.02 * np.sin(g[:, 0] / 2.5) * np.cos(g[:, 1] / 3.0)
        return np.c_[g, z + rng.normal(0, noise_m, n)]

    target = make_target(field(40000, 0.01))  # a map: 1 cm noise
    scan = field(15000, 0.02)  # a scan with the LiDAR's 2 cm
    prior = se3.pose_from_xyz_yaw(0.3, -0.2, 0.05, 0.02)
    print("registration on a flat field from a prior off by (0.3, -0.2) m, 1.1 deg:")
    for name, f in (("point_to_plane", register), ("register_observed", register_observed)):
        times = []
        for _ in range(5):
            t = time.perf_counter()
            out = f(scan, target, prior, RegistrationConfig())
            times.append(time.perf_counter() - t)
        res = out.result if name == "register_observed" else out
        d = se3.relative(prior, res.T_target_source)
        if name == "register_observed":
            lam = np.array2string(out.scaled_eigenvalues, precision=2)
            print(f"  scaled Hessian eigenvalues {lam}, {out.num_observed} observed")
        print(
            f"  {name:18s}: median {1e3 * np.median(times):6.1f} ms, moved x {d[0, 3]:+.3f} m "
            f"y {d[1, 3]:+.3f} m yaw {np.degrees(se3.yaw_of(d)):+.2f} deg, z to "
            f"{res.T_target_source[2, 3]:+.3f} m, converged {res.converged}"
        )


if __name__ == "__main__":
    drift_table()
    registration_cost()
