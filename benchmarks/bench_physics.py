"""Real-time factor of the Warthog physics over a parking-lot-sized height field.

Drives the ``parking`` preset's default route (a 350 m loop over its heightfield, curbs and
parked cars as height) with the pure-pursuit follower, and prints the real-time factor of the
physics alone and the mean number of wheels in contact. ``--synthetic`` instead slaloms over
a 140 x 120 m synthetic lot.

Run: ``python benchmarks/bench_physics.py [--sim-seconds 120] [--synthetic]``
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from virtr.core import path as P
from virtr.core import se3
from virtr.sim.follower import PurePursuit
from virtr.sim.physics import PhysicsConfig, WarthogSim
from virtr.world.model import Heightfield


def parking_heightfield(seed: int = 0) -> Heightfield:
    """A 140 x 120 m synthetic parking lot: undulating ground, curbs, cars and buildings."""
    rng = np.random.default_rng(seed)
    res = 0.25
    W, H = int(140 / res) + 1, int(120 / res) + 1
    x = np.arange(W) * res
    y = np.arange(H) * res
    X, Y = np.meshgrid(x, y)
    ground = 0.15 * np.sin(X / 9.0) * np.cos(Y / 11.0) + 0.002 * X
    ground[(Y > 58) & (Y < 58.5)] += 0.12  # a curb line
    surface = ground.copy()
    for _ in range(40):  # parked cars
        cx, cy = rng.uniform(10, 130), rng.uniform(10, 110)
        if abs(cy - 60) < 20:  # keep a 36 m wide central aisle free
            continue
        m = (np.abs(X - cx) < 2.2) & (np.abs(Y - cy) < 0.9)
        surface[m] = ground[m] + 1.5
    for cx, cy, hx, hy in [(20, 100, 10, 8), (115, 15, 12, 7)]:  # buildings
        m = (np.abs(X - cx) < hx) & (np.abs(Y - cy) < hy)
        surface[m] = ground[m] + 8.0
    return Heightfield(np.array([-70.0, -60.0]), res, ground, surface)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sim-seconds", type=float, default=120.0)
    ap.add_argument("--control-period", type=float, default=0.05, help="s between commands")
    ap.add_argument("--synthetic", action="store_true", help="slalom on a synthetic lot")
    args = ap.parse_args()

    if args.synthetic:
        hf, source, follower = parking_heightfield(), "synthetic 140 x 120 m lot", None
        start = (-60.0, 0.0, 0.0)
    else:
        from virtr.world.presets import build_world

        world = build_world("parking")
        hf, source = world.heightfield, "parking preset, default route"
        follower = PurePursuit(world.default_route_xy_m)
        r = follower.route_xy_m
        start = (float(r[0, 0]), float(r[0, 1]), float(P.headings_rad(r[:20])[0]))
    t0 = time.perf_counter()
    sim = WarthogSim(hf, config=PhysicsConfig(), seed=0)
    t_build = time.perf_counter() - t0
    t0 = time.perf_counter()
    sim.reset(*start)
    t_reset = time.perf_counter() - t0

    n = int(round(args.sim_seconds / args.control_period))
    contacts = np.empty(n)
    wall = 0.0
    cpu0 = time.process_time()
    for i in range(n):
        if follower is None:
            t = i * args.control_period
            v, omega = 1.5 + 0.5 * np.sin(0.2 * t), 0.3 * np.cos(0.5 * t)
        else:
            T = sim.T_map_base
            v, omega = follower.command(T[0, 3], T[1, 3], float(se3.yaw_of(T)))
            if follower.done:
                contacts = contacts[:i]
                break
        t0 = time.perf_counter()
        sim.step(v, omega, args.control_period)
        wall += time.perf_counter() - t0
        contacts[i] = sim.wheels_in_contact()

    cpu = time.process_time() - cpu0
    H, W = hf.shape
    print(f"terrain: {source}, {W} x {H} cells at {hf.resolution_m} m")
    print(
        f"model build: {t_build:.2f} s, "
        f"reset (settle {sim.config.settle_time_s} s): {t_reset:.2f} s"
    )
    print(
        f"driving: {sim.time_s:.1f} s simulated in {wall:.2f} s of physics, "
        f"real-time factor {sim.time_s / wall:.1f}x "
        f"({sim.config.timestep_s * 1e3:.1f} ms steps, {args.control_period * 1e3:.0f} ms commands)"
    )
    print(
        f"CPU time of the loop: {cpu:.2f} s, CPU real-time factor {sim.time_s / cpu:.1f}x "
        "(less sensitive to other load on the machine than the wall-clock figure)"
    )
    print(f"mean wheels in contact: {contacts.mean():.3f} of 4 (min {contacts.min():.0f})")
    if follower is not None:
        print(f"route progress: {follower.progress_m:.1f} of {follower.length_m:.1f} m")


if __name__ == "__main__":
    main()
