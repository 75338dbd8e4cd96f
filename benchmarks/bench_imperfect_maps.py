"""Repeats on imperfect maps: the paper's rigid localization against the deformation-aware one.

For each preset and reconstruction-error model, builds a twin site as a user would (``virtr
world``, ``virtr reconstruct --backend model`` with that error model, ``virtr teach``, ``virtr
map``), then runs one closed-loop repeat of the whole default route per localization mode
(``virtr repeat --localization rigid`` = the paper's; ``deformable`` = the map's strain estimated
with the pose; ``metric`` = rigid registration fused with the odometry; ``auto`` = virtr's
default, which picks metric or deformable from the map's declared error model; ``corrected`` =
a first ``auto`` pass with ``--record-map``, ``virtr correct`` from it, then a repeat of the
corrected route with the next seed: the map-correcting experience) and prints per run:
completed or why not, true (measured) lateral RMSE and max, the T&R-estimated RMSE, the share
of the route where the true error lay inside the robot's own 95 % band, the estimated map scale
range, and the estimator's per-scan median time.

Error models (``--models``):

- ``default``: the model backend's defaults (5 cm noise, 5 cm drift, no scale error);
- ``realistic``: as bad as dense reconstructions of real drone photos are against a reference
  photogrammetry product (noise 0.10 m, drift 0.3 m, scale error 1 %, floaters 2 %);
- ``scale4``: ``realistic`` with a 4 % scale error.

    python benchmarks/bench_imperfect_maps.py [--presets parking dome] \\
        [--models default realistic scale4] [--modes rigid auto] [--out DIR]
"""

from __future__ import annotations

import argparse
import json
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

MODELS = {
    "default": [],
    "realistic": [
        "--noise",
        "0.10",
        "--drift-amplitude",
        "0.3",
        "--scale-error",
        "0.01",
        "--floaters",
        "0.02",
    ],
    "scale4": [
        "--noise",
        "0.10",
        "--drift-amplitude",
        "0.3",
        "--scale-error",
        "0.04",
        "--floaters",
        "0.02",
    ],
}


def virtr(*args: str) -> str:
    """Run a virtr command, return its output (raise with it on failure)."""
    cmd = [sys.executable, "-m", "virtr.cli.main", *args]
    p = subprocess.run(cmd, capture_output=True, text=True)
    if p.returncode not in (0, 2):  # 2: a repeat that did not complete (reported below)
        raise SystemExit(f"{' '.join(args)} failed:\n{p.stdout}\n{p.stderr}")
    return p.stdout if p.returncode == 0 else p.stdout + p.stderr.strip()


def build_site(site: Path, preset: str, model: str) -> None:
    if (site / "routes" / "default" / "graph.sqlite").is_file():
        return
    virtr("world", "--preset", preset, "--out", str(site))
    virtr("reconstruct", "--site", str(site), "--backend", "model", *MODELS[model])
    virtr("teach", "--site", str(site), "--route", "default")
    virtr("map", "--site", str(site), "--route", "default")


def repeat(site: Path, route: str, *options: str) -> tuple[str, dict]:
    """One ``virtr repeat`` of the route: its run id and summary."""
    txt = virtr("repeat", "--site", str(site), "--route", route, "--no-graph", *options)
    run_id = re.findall(r"^(\S+): (?:completed|NOT completed)", txt, re.M)[-1]
    return run_id, json.loads((site / "runs" / route / run_id / "summary.json").read_text())


def report(preset: str, model: str, mode: str, s: dict) -> str:
    state = "completed" if s["completed"] else f"STOPPED ({s['stop_reason']})"
    band = s.get("lateral_band95_coverage")
    scales = [d["scale"] for d in s.get("map_distortion", [])]
    scale = f"{min(scales):.3f}-{max(scales):.3f}" if scales else "-"
    return (
        f"{preset:8s} {model:9s} {mode:10s} {state}; true lateral RMSE "
        f"{s.get('true_lateral_rmse_m', float('nan')) * 100:.1f} cm, max "
        f"{s.get('true_lateral_max_m', float('nan')) * 100:.1f} cm; estimated RMSE "
        f"{s['estimated_lateral_rmse_m'] * 100:.1f} cm; inside own 95 % band "
        + (f"{band * 100:.0f} %" if band is not None else "-")
        + f"; map scale {scale}; localized {s['localized_fraction'] * 100:.0f} %; "
        f"estimator {s['estimator_ms_median']:.1f} ms median"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--presets", nargs="+", default=["parking", "dome"])
    ap.add_argument("--models", nargs="+", default=["default", "realistic", "scale4"])
    ap.add_argument(
        "--modes",
        nargs="+",
        default=["rigid", "auto"],
        choices=["rigid", "metric", "deformable", "auto", "corrected"],
    )
    ap.add_argument("--map-sigma", type=float, default=None, help="virtr repeat --map-sigma")
    ap.add_argument("--out", type=Path, default=None, help="keep the sites here")
    args = ap.parse_args()
    out = args.out or Path(tempfile.mkdtemp(prefix="virtr-imperfect-"))
    lines = []
    for preset in args.presets:
        for model in args.models:
            site = out / f"{preset}_{model}"
            t0 = time.perf_counter()
            build_site(site, preset, model)
            print(f"site {site}: built in {time.perf_counter() - t0:.0f} s", flush=True)
            for mode in args.modes:
                extra = [] if args.map_sigma is None else ["--map-sigma", str(args.map_sigma)]
                if mode == "corrected":  # a first pass, the correction, a repeat of it
                    run_id, s = repeat(site, "default", "--localization", "auto", "--record-map")
                    lines.append(report(preset, model, "1st pass", s))
                    print(lines[-1], flush=True)
                    if not s["completed"]:
                        continue
                    txt = virtr(
                        "correct", "--site", str(site), "--route", "default", "--run", run_id,
                        "--overwrite",
                    )  # fmt: skip
                    if not txt.startswith("corrected route"):  # refused: say so, go on
                        lines.append(f"{preset:8s} {model:9s} corrected  NOT corrected: {txt}")
                        print(lines[-1], flush=True)
                        continue
                    print(txt, flush=True)  # per 25 m: shift, scale, nearest structure
                    _, s = repeat(site, "default-corrected", "--seed", "1", *extra)
                else:
                    _, s = repeat(site, "default", "--localization", mode, *extra)
                lines.append(report(preset, model, mode, s))
                print(lines[-1], flush=True)
    print("\nsummary (one closed-loop repeat each, full default route, repeat day):")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
