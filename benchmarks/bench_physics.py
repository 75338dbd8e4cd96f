"""Real-time factor of the Warthog physics over a parking-lot-sized height field.

Builds a 140 x 120 m terrain at 0.25 m resolution (gentle undulation, curbs, parked-car and
building boxes; or the world package's ``parking`` preset if it exists), drives a fixed
seeded loop of (v, omega) commands and prints the real-time factor and the mean number of
wheels in contact.

Run: ``python benchmarks/bench_physics.py [--sim-seconds 60]``
"""

from __future__ import annotations

import argparse
import time

import numpy as np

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


def load_heightfield() -> tuple[Heightfield, str]:
    """The world package's parking preset if available, else the synthetic lot."""
    try:
        from virtr.world.presets import build_world  # type: ignore[import-not-found]

        return build_world("parking").heightfield, "virtr.world.presets parking"
    except Exception:  # noqa: BLE001 - optional dependency on a sibling package
        return parking_heightfield(), "synthetic 140 x 120 m lot"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sim-seconds", type=float, default=60.0)
    ap.add_argument("--control-period", type=float, default=0.05, help="s between commands")
    args = ap.parse_args()

    hf, source = load_heightfield()
    t0 = time.perf_counter()
    sim = WarthogSim(hf, config=PhysicsConfig(), seed=0)
    t_build = time.perf_counter() - t0
    # Start in the lot's central aisle (y ~ 0, no cars) and slalom along +x over the curb.
    t0 = time.perf_counter()
    sim.reset(-60.0, 0.0, 0.0)
    t_reset = time.perf_counter() - t0

    n = int(round(args.sim_seconds / args.control_period))
    contacts = np.empty(n)
    t0 = time.perf_counter()
    for i in range(n):
        t = i * args.control_period
        v = 1.5 + 0.5 * np.sin(0.2 * t)
        omega = 0.3 * np.cos(0.5 * t)  # heading 0.6 sin(0.5 t): zero mean
        sim.step(v, omega, args.control_period)
        contacts[i] = sim.wheels_in_contact()
    wall = time.perf_counter() - t0

    H, W = hf.shape
    print(f"terrain: {source}, {W} x {H} cells at {hf.resolution_m} m")
    print(
        f"model build: {t_build:.2f} s, "
        f"reset (settle {sim.config.settle_time_s} s): {t_reset:.2f} s"
    )
    print(
        f"driving: {sim.time_s:.1f} s simulated in {wall:.2f} s wall, "
        f"real-time factor {sim.time_s / wall:.1f}x "
        f"({sim.config.timestep_s * 1e3:.1f} ms steps, {args.control_period * 1e3:.0f} ms commands)"
    )
    print(f"mean wheels in contact: {contacts.mean():.3f} of 4 (min {contacts.min():.0f})")
    x, y = sim.T_map_base[:2, 3]
    print(f"final pose: x = {x:.2f} m, y = {y:.2f} m")


if __name__ == "__main__":
    main()
