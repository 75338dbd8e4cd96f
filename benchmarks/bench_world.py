"""Time ``build_world`` for every preset; print triangles, vertices and seconds (target <= 60 s).

Usage: python benchmarks/bench_world.py [--seed N] [--repeat K]
"""

from __future__ import annotations

import argparse
import time

from virtr.world import PRESETS, build_world


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--repeat", type=int, default=1, help="builds per preset; the best is shown")
    args = ap.parse_args()
    print(f"{'preset':<10}{'triangles':>12}{'vertices':>12}{'route_m':>10}{'seconds':>10}")
    for name in PRESETS:
        best = float("inf")
        for _ in range(args.repeat):
            t0 = time.perf_counter()
            w = build_world(name, args.seed)
            best = min(best, time.perf_counter() - t0)
        md = w.metadata
        print(f"{name:<10}{md['num_triangles']:>12,}{md['num_vertices']:>12,}"
              f"{md['route_length_m']:>10.1f}{best:>10.2f}")  # fmt: skip


if __name__ == "__main__":
    main()
