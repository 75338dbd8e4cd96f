"""Seeded synthetic paths and an ideal unicycle with first-order actuator lag, for the tests."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


def rounded_rectangle(
    length_m: float = 20.0, width_m: float = 10.0, radius_m: float = 3.0, spacing_m: float = 0.05
) -> np.ndarray:
    """(N, 3) x-y-yaw closed loop, counter-clockwise, starting mid-way along the bottom side.

    The last point is the first one again, so the route's end lies on its start.
    """
    a, b, r = length_m / 2 - radius_m, width_m / 2 - radius_m, radius_m
    pts = []
    # Centres of the corner arcs, counter-clockwise from the bottom-right corner.
    corners = [(a, -b, -np.pi / 2), (a, b, 0.0), (-a, b, np.pi / 2), (-a, -b, np.pi)]
    for cx, cy, th0 in corners:
        th = np.linspace(th0, th0 + np.pi / 2, 200)
        pts.append(np.stack([cx + r * np.cos(th), cy + r * np.sin(th)], 1))
    poly = np.vstack([np.array([[0.0, -b - r]]), *pts, np.array([[0.0, -b - r]])])
    seg = np.linalg.norm(np.diff(poly, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    q = np.arange(0.0, s[-1], spacing_m)
    q = np.append(q, s[-1])
    xy = np.stack([np.interp(q, s, poly[:, 0]), np.interp(q, s, poly[:, 1])], 1)
    d = np.diff(xy, axis=0)
    yaw = np.arctan2(d[:, 1], d[:, 0])
    yaw = np.append(yaw, yaw[-1])
    return np.column_stack([xy, yaw])


@dataclass
class LaggedUnicycle:
    """Ideal unicycle whose (v, omega) follow the commands with a first-order lag.

    Attributes:
        state: (3,) x [m], y [m], yaw [rad].
        tau_s: actuator time constant, seconds.
        substep_s: integration step, seconds.
    """

    state: np.ndarray
    tau_s: float = 0.1
    substep_s: float = 0.005
    u: np.ndarray = field(default_factory=lambda: np.zeros(2))

    def step(self, v_cmd: float, omega_cmd: float, duration_s: float) -> np.ndarray:
        """Advance by ``duration_s`` seconds under a constant command; returns the state."""
        n = max(1, int(round(duration_s / self.substep_s)))
        h = duration_s / n
        cmd = np.array([v_cmd, omega_cmd])
        for _ in range(n):
            self.u = self.u + (cmd - self.u) * (1.0 - np.exp(-h / self.tau_s))
            v, w = self.u
            th = self.state[2] + 0.5 * h * w
            self.state = self.state + h * np.array([v * np.cos(th), v * np.sin(th), w])
        return self.state
