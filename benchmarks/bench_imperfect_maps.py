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
        [--models default realistic scale4] [--modes rigid auto] [--map-seeds 0 1 2] [--out DIR]

``--map-seeds`` draws the reconstruction's error again (``virtr reconstruct --seed``): the bars
hold for an error model, and one draw can put its largest bend where nothing observes it.
"""

from __future__ import annotations

import argparse
import itertools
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


def run_virtr(*args: str) -> tuple[int, str]:
    """Run a virtr command: its exit status and output (stdout, then stderr when it failed)."""
    cmd = [sys.executable, "-m", "virtr.cli.main", *args]
    p = subprocess.run(cmd, capture_output=True, text=True)
    return p.returncode, p.stdout if p.returncode == 0 else p.stdout + p.stderr.strip()


def virtr(*args: str, refusal_ok: bool = False) -> str:
    """Run a virtr command, return its output (raise with it on failure).

    Args:
        refusal_ok: exit status 2 (a repeat that did not complete, a refused correction)
            returns its output with the error instead of raising; the caller reports it.
    """
    rc, txt = run_virtr(*args)
    if rc != 0 and not (refusal_ok and rc == 2):
        raise SystemExit(f"{' '.join(args)} failed:\n{txt}")
    return txt


def build_site(site: Path, preset: str, model: str, map_seed: int) -> None:
    if (site / "routes" / "default" / "graph.sqlite").is_file():
        return
    virtr("world", "--preset", preset, "--out", str(site))
    virtr(
        "reconstruct", "--site", str(site), "--backend", "model", *MODELS[model],
        "--seed", str(map_seed),
    )  # fmt: skip
    rc, txt = run_virtr("teach", "--site", str(site), "--route", "default")
    if rc == 2 and "cannot be driven" in txt:  # a draw whose bent walls reach the route
        why = " ".join(txt.split("cannot be driven", 1)[1].split())
        print(f"site {site}: teach refused ({why[:160]}); taught with --force", flush=True)
        virtr("teach", "--site", str(site), "--route", "default", "--force")
    elif rc != 0:
        raise SystemExit(f"virtr teach failed:\n{txt}")
    virtr("map", "--site", str(site), "--route", "default")


def repeat(site: Path, route: str, *options: str) -> tuple[str, dict]:
    """One ``virtr repeat`` of the route: its run id and summary."""
    txt = virtr(
        "repeat", "--site", str(site), "--route", route, "--no-graph", *options, refusal_ok=True
    )
    found = re.findall(r"^(\S+): (?:completed|NOT completed)", txt, re.M)
    if not found:
        raise SystemExit(f"virtr repeat of {route!r} on {site} printed no run:\n{txt}")
    run_id = found[-1]
    return run_id, json.loads((site / "runs" / route / run_id / "summary.json").read_text())


BARS = {
    "default": {"rmse_m": 0.03},
    "realistic": {"rmse_m": 0.10, "max_m": 0.25},
    "scale4": {"rmse_m": 0.15},
}
"""Issue 13's bars per error model, on the true lateral error of a completed repeat (the
default model's only on parking: "must not get worse, <= 3 cm on parking"); every model also
asks that the true error lie inside the robot's own 95 % band on >= 90 % of the route. The
estimator's per-scan median (<= 25 ms) is printed but not checked: on a shared machine it
measures the machine's load as much as the estimator."""
BAND_BAR = 0.90


def bar_check(preset: str, model: str, s: dict) -> str:
    """``"pass"`` or ``"FAIL (what)"`` of one run's summary against :data:`BARS`."""
    bars = {} if model == "default" and preset != "parking" else BARS.get(model, {})
    failed = [] if s["completed"] else ["not completed"]
    for key, name in (("rmse_m", "true_lateral_rmse_m"), ("max_m", "true_lateral_max_m")):
        if key in bars and not s.get(name, float("inf")) <= bars[key]:
            failed.append(f"{key[:-2]} > {bars[key] * 100:g} cm")
    band = s.get("lateral_band95_coverage")
    if band is not None and band < BAND_BAR:
        failed.append(f"band < {BAND_BAR * 100:g} %")
    return "pass" if not failed else "FAIL (" + ", ".join(failed) + ")"


def report(preset: str, model: str, mode: str, s: dict, label: str | None = None) -> str:
    """One printed line of a run's summary, with :func:`bar_check`; ``label`` names the
    model in the line (e.g. with its map seed), default ``model``."""
    state = "completed" if s["completed"] else f"STOPPED ({s['stop_reason']})"
    band = s.get("lateral_band95_coverage")
    scales = [d["scale"] for d in s.get("map_distortion", [])]
    scale = f"{min(scales):.3f}-{max(scales):.3f}" if scales else "-"
    return (
        f"{preset:8s} {label or model:9s} {mode:10s} {state}; true lateral RMSE "
        f"{s.get('true_lateral_rmse_m', float('nan')) * 100:.1f} cm, max "
        f"{s.get('true_lateral_max_m', float('nan')) * 100:.1f} cm; estimated RMSE "
        f"{s['estimated_lateral_rmse_m'] * 100:.1f} cm; inside own 95 % band "
        + (f"{band * 100:.0f} %" if band is not None else "-")
        + f"; map scale {scale}; localized {s['localized_fraction'] * 100:.0f} %; "
        f"estimator {s['estimator_ms_median']:.1f} ms median; bar {bar_check(preset, model, s)}"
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
    ap.add_argument(
        "--map-seeds",
        nargs="+",
        type=int,
        default=[0],
        help="seeds of the reconstruction's error (virtr reconstruct --seed): each is another "
        "draw of the same error model's drift, so a bar can be checked over several maps",
    )
    ap.add_argument("--out", type=Path, default=None, help="keep the sites here")
    args = ap.parse_args()
    out = args.out or Path(tempfile.mkdtemp(prefix="virtr-imperfect-"))
    lines = []
    for preset, model, map_seed in itertools.product(args.presets, args.models, args.map_seeds):
        label = model + (f"/map{map_seed}" if map_seed else "")  # one site per error draw
        site = out / (f"{preset}_{model}" + (f"_map{map_seed}" if map_seed else ""))
        t0 = time.perf_counter()
        build_site(site, preset, model, map_seed)
        print(f"site {site}: built in {time.perf_counter() - t0:.0f} s", flush=True)
        for mode in args.modes:
            extra = [] if args.map_sigma is None else ["--map-sigma", str(args.map_sigma)]
            if mode == "corrected":  # a first pass, the correction, a repeat of it
                run_id, s = repeat(site, "default", "--localization", "auto", "--record-map")
                lines.append(report(preset, model, "1st pass", s, label))
                print(lines[-1], flush=True)
                if not s["completed"]:
                    continue
                txt = virtr(
                    "correct", "--site", str(site), "--route", "default", "--run", run_id,
                    "--overwrite", refusal_ok=True,
                )  # fmt: skip
                if not txt.startswith("corrected route"):  # refused: say so, go on
                    lines.append(f"{preset:8s} {label:9s} corrected  NOT corrected: {txt}")
                    print(lines[-1], flush=True)
                    continue
                print(txt, flush=True)  # per 25 m: shift, scale, nearest structure
                _, s = repeat(site, "default-corrected", "--seed", "1", *extra)
            else:
                _, s = repeat(site, "default", "--localization", mode, *extra)
            lines.append(report(preset, model, mode, s, label))
            print(lines[-1], flush=True)
    print("\nsummary (one closed-loop repeat each, full default route, repeat day):")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
