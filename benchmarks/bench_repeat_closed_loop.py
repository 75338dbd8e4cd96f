"""Closed-loop repeats in the twin: tracking error, safety stops and speed vs real time.

Runs the experiment (world with markings -> model reconstruction -> virtual teach + map ->
LT&R teach -> N repeats of each with full OS1-128 scans on a repeat day) for one preset with
one worker (so the speed is one repeat's own), then prints per repeat: completed / stop reason,
true lateral RMSE and max, T&R-estimated RMSE, localized share, real-time factor, and the
estimator's per-scan latency; and the Table II the experiment wrote.

    python benchmarks/bench_repeat_closed_loop.py [--preset parking] [--repeats 2] [--out DIR]
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--preset", default="parking")
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--route-length", type=float, default=None, help="m (default: whole route)")
    ap.add_argument("--lidar", default="os1-128")
    ap.add_argument("--out", type=Path, default=None, help="keep the experiment here")
    args = ap.parse_args()

    from virtr.core.config import replace_checked
    from virtr.experiment.runner import ExperimentConfig, run_experiment
    from virtr.repeat.loop import RepeatConfig

    out = args.out or Path(tempfile.mkdtemp(prefix="virtr-bench-"))
    cfg = ExperimentConfig(
        presets=(args.preset,),
        repeats=(args.repeats,),
        route_length_m=args.route_length,
        workers=1,
        repeat=replace_checked(RepeatConfig(), lidar_preset=args.lidar),
    )
    t0 = time.perf_counter()
    run_experiment(out, cfg)
    print(f"{args.preset}: experiment in {(time.perf_counter() - t0) / 60:.1f} min -> {out}")
    for route in ("virtr", "ltr"):
        for f in sorted((out / args.preset / "runs" / route).glob("*/summary.json")):
            s = json.loads(f.read_text())
            state = "completed" if s["completed"] else f"STOPPED: {s['stop_reason']}"
            print(
                f"  {route:5s} {s['run_id']}: {state}; {s['route_length_m']:.0f} m, true lateral "
                f"RMSE {s['true_lateral_rmse_m'] * 100:.1f} cm, max "
                f"{s['true_lateral_max_m'] * 100:.1f} cm; estimated RMSE "
                f"{s['estimated_lateral_rmse_m'] * 100:.1f} cm; localized "
                f"{s['localized_fraction'] * 100:.0f} %; {s['real_time_factor']:.2f}x real time; "
                f"estimator {s['estimator_ms_median']:.1f} ms median, "
                f"{s['estimator_ms_p99']:.1f} ms p99; MPC {s['mpc_ms_median']:.2f} ms"
            )
    print((out / "evaluation" / "table_ii.md").read_text())


if __name__ == "__main__":
    main()
