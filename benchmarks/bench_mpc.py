"""Solve time of the unicycle MPC and closed-loop tracking error on a curvy loop.

Drives an ideal unicycle with a first-order actuator lag around a closed, curvy loop (a
rounded polar curve of ~200 m whose end is its start) with :class:`PathTracker` at 10 Hz, from
estimated poses with seeded Gaussian noise, lap after lap until ``--solves`` MPC solves have
run. Prints the median / p90 / p99 / max solve time, the iterations, and the true lateral
RMSE / max against the path.

Run: ``python benchmarks/bench_mpc.py [--solves 2000] [--noise-m 0.01] [--tau-s 0.1]``
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from virtr.control.tracker import PathTracker
from virtr.core import path as P


def curvy_loop(radius_m: float = 30.0, wobble_m: float = 4.0, lobes: int = 5) -> np.ndarray:
    """(N, 2) closed loop r(t) = R + A sin(lobes t), counter-clockwise, 5 cm spacing."""
    t = np.linspace(0.0, 2 * np.pi, 20001)
    r = radius_m + wobble_m * np.sin(lobes * t)
    xy = np.stack([r * np.cos(t), r * np.sin(t)], 1)
    return P.resample(xy, 0.05)


def lagged_unicycle_step(state, u, cmd, duration_s, tau_s, substep_s=0.005):
    """Advance (x, y, yaw) with inputs u following cmd by a first-order lag; returns both."""
    n = max(1, int(round(duration_s / substep_s)))
    h = duration_s / n
    a = 1.0 - np.exp(-h / tau_s)
    for _ in range(n):
        u = u + (cmd - u) * a
        th = state[2] + 0.5 * h * u[1]
        state = state + h * np.array([u[0] * np.cos(th), u[0] * np.sin(th), u[1]])
    return state, u


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--solves", type=int, default=2000)
    ap.add_argument("--noise-m", type=float, default=0.01, help="pose noise sigma (yaw: /5)")
    ap.add_argument("--tau-s", type=float, default=0.1, help="actuator lag time constant")
    ap.add_argument("--tick-s", type=float, default=0.1, help="control period")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()

    path = curvy_loop()
    t_build = time.perf_counter()
    tracker = PathTracker(path)
    t_build = time.perf_counter() - t_build
    rng = np.random.default_rng(args.seed)
    sigma = np.array([args.noise_m, args.noise_m, args.noise_m / 5.0])
    solve_s, iters, lateral, failures, laps, end_err = [], [], [], 0, 0, []
    t_wall = time.perf_counter()
    while len(solve_s) < args.solves:
        tracker.reset()
        state, u = np.array([*path[0], np.arctan2(*(path[1] - path[0])[::-1])]), np.zeros(2)
        while len(solve_s) < args.solves:
            cmd = tracker.update(state + rng.normal(0.0, sigma))
            if cmd.done:
                laps += 1
                end_err.append(np.hypot(*(state[:2] - tracker.end_xyyaw[:2])))
                break
            solve_s.append(cmd.solve_time_s)
            iters.append(cmd.solution.iterations)
            if not cmd.ok:
                failures += 1
                break
            state, u = lagged_unicycle_step(
                state, u, np.array([cmd.v_mps, cmd.omega_radps]), args.tick_s, args.tau_s
            )
            lateral.append(state[:2])
        if failures:
            break
    t_wall = time.perf_counter() - t_wall
    ms = np.array(solve_s) * 1e3
    lat = P.signed_lateral_distance(path, np.array(lateral))
    print(f"route: curvy loop, {P.arc_length(path):.1f} m, tracker built in {t_build:.3f} s")
    print(
        f"closed loop: {len(ms)} solves, {laps} full lap(s), {failures} failure(s), "
        f"tick {args.tick_s} s, lag tau {args.tau_s} s, pose noise {args.noise_m} m"
    )
    print(
        f"MPC solve time [ms]: median {np.median(ms):.3f}  p90 {np.percentile(ms, 90):.3f}  "
        f"p99 {np.percentile(ms, 99):.3f}  max {ms.max():.3f}  (first {ms[0]:.3f})"
    )
    print(f"OSQP iterations: median {np.median(iters):.0f}  max {np.max(iters)}")
    print(
        f"true lateral error: RMSE {np.sqrt(np.mean(lat**2)) * 100:.2f} cm  "
        f"max {np.abs(lat).max() * 100:.2f} cm"
    )
    if end_err:
        print(f"goal error at done: {', '.join(f'{e:.3f}' for e in end_err)} m")
    print(f"wall time per tick (tracker + sim): {t_wall / len(ms) * 1e3:.3f} ms")


if __name__ == "__main__":
    main()
