"""Render the top-down preview of every preset into docs/world_<preset>.png.

Usage: python benchmarks/world_previews.py [--out docs] [--seed N]
"""

from __future__ import annotations

import argparse
from pathlib import Path

from virtr.world import PRESETS, build_world, place_markers, render_preview


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--out", type=Path, default=Path(__file__).resolve().parents[1] / "docs")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    for name in PRESETS:
        w = place_markers(build_world(name, args.seed), lateral_offset_m=1.0, spacing_m=20.0)
        p = render_preview(w, args.out / f"world_{name}.png")
        print(f"{p}  {p.stat().st_size / 1024:.0f} KB")


if __name__ == "__main__":
    main()
