"""Localizability forecast against the twin repeat: hit and false-alarm rates per preset.

Per preset: build a site (``virtr world --preset P``, ``virtr reconstruct --backend model``,
``virtr teach --route default``, ``virtr map``; stages already in ``--out`` are kept), run the
forecast (before any repeat is looked at), run one twin repeat bounded by ``--max-duration``
simulated seconds (default changes of a repeat day: 20 % of the cars moved, 3 pedestrians;
the Warthog's wheel odometry as the motion prior, ``virtr repeat --wheel-odometry``: the
forecast marks where the repeat will rely on it),
and score the forecast's stretches against the repeat's stretches of weak localization (the
evaluation's definition, :func:`virtr.evaluate.runs.weak_stretches_m`: scans without an
accepted registration, merged, >= 0.5 m). Only the stretches the repeat drove are scored.

Prints per preset: the forecast (weak stretches, share, time), the repeat (how far, stop
reason, localized share, weak intervals) and the score: hit rate (repeat-weak stretches the
forecast flagged) and false-alarm rate (repeat-good stretches the forecast flagged), strict
and with a matching tolerance along the route (``--tolerance``, half a stretch: a weak
interval a metre past a flagged stretch's end counts as predicted). CPU-heavy: run it niced.

    nice -n 10 python benchmarks/bench_forecast.py [--presets parking dome campus grassy]
        [--out DIR] [--max-duration 200] [--seed 0] [--no-wheel-odometry]
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path


def _build(site: Path, preset: str) -> None:
    from virtr.cli.main import main

    s, r = str(site), site / "routes" / "default"
    steps = [
        (site / "site.json", ["world", "--preset", preset, "--out", s]),
        (site / "recon" / "recon.json", ["reconstruct", "--site", s, "--backend", "model"]),
        (r / "teach_path.csv", ["teach", "--site", s, "--route", "default"]),
        (r / "graph.sqlite", ["map", "--site", s, "--route", "default"]),
    ]
    for done, argv in steps:
        if not done.is_file() and main(argv) != 0:
            raise SystemExit(f"{preset}: `virtr {' '.join(argv)}` failed")


def _repeat(site: Path, max_duration_s: float, seed: int, wheel: bool) -> Path:
    """The route's latest run with this motion prior (run one when there is none)."""
    from virtr.cli.main import main

    runs = site / "runs" / "default"

    def done() -> list[Path]:
        out = []
        for p in sorted(runs.glob("*/summary.json")) if runs.is_dir() else []:
            c = json.loads((p.parent / "config.json").read_text())
            if (c.get("wheel_odometry") is not None) == wheel and c.get("seed") == seed:
                out.append(p.parent)
        return out

    if not done():
        argv = ["repeat", "--site", str(site), "--route", "default", "--seed", str(seed),
                "--max-duration", str(max_duration_s), "--no-graph"]  # fmt: skip
        main(argv + (["--wheel-odometry"] if wheel else []))  # exit 2: a bounded run times out
    return done()[-1]


def _intervals(iv: list[tuple[float, float]], most: int = 6) -> str:
    """``a-b m, ...`` of at most ``most`` intervals (merged where they touch), 'none'."""
    merged: list[list[float]] = []
    for a, b in iv:
        if merged and a <= merged[-1][1] + 1e-6:
            merged[-1][1] = max(merged[-1][1], b)
        else:
            merged.append([a, b])
    text = ", ".join(f"{a:.1f}-{b:.1f} m" for a, b in merged[:most])
    more = f" (+{len(merged) - most} more)" if len(merged) > most else ""
    return (text + more) or "none"


def _pct(x: float | None) -> str:
    return "n/a" if x is None else f"{x * 100:.0f} %"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--presets", nargs="+", default=["parking", "dome", "campus", "grassy"])
    ap.add_argument("--out", type=Path, default=None, help="keep the sites here (resumes)")
    ap.add_argument("--max-duration", type=float, default=200.0, help="repeat limit, sim s")
    ap.add_argument("--seed", type=int, default=0, help="seed of the forecast and the repeat")
    ap.add_argument(
        "--tolerance",
        type=float,
        default=2.5,
        help="matching tolerance along the route, m (printed beside the strict score)",
    )
    ap.add_argument(
        "--no-wheel-odometry",
        action="store_true",
        help="repeat with the constant-velocity prior (the repeat's default; on grassy it then "
        "stops within its first metre, so only one stretch is scored)",
    )
    args = ap.parse_args()

    from virtr.core.config import replace_checked
    from virtr.forecast import (
        ForecastConfig,
        forecast_dir,
        run_forecast,
        run_weak_stretches,
        score_stretches,
        write_forecast,
    )

    out = args.out or Path(tempfile.mkdtemp(prefix="virtr-bench-forecast-"))
    cfg = replace_checked(ForecastConfig(), seed=args.seed)
    tols = (0.0, args.tolerance)
    totals = {t: {"hits": 0, "misses": 0, "false_alarms": 0, "correct_good": 0} for t in tols}
    for preset in args.presets:
        site = out / preset
        t0 = time.perf_counter()
        _build(site, preset)
        t_build = time.perf_counter() - t0
        f = run_forecast(site, "default", cfg)  # before the repeat: teach map + recon only
        write_forecast(f, forecast_dir(site, "default"), site)
        t0 = time.perf_counter()
        run = _repeat(site, args.max_duration, args.seed, not args.no_wheel_odometry)
        t_rep = time.perf_counter() - t0
        s = json.loads((run / "summary.json").read_text())
        weak_m, reached_m = run_weak_stretches(run)
        state = "completed" if s["completed"] else f"stopped: {s['stop_reason']}"
        fw = f.weak_stretches()
        print(
            f"{preset}: forecast {len(fw)}/{len(f.stretches)} stretches weak "
            f"({f.weak_share * 100:.0f} % of {f.route_length_m:.0f} m; {f.seconds:.0f} s; "
            f"{_intervals([(x.start_m, x.end_m) for x in fw])}); "
            f"{'wheel-odometry' if not args.no_wheel_odometry else 'constant-velocity'} "
            f"repeat {run.name} drove {reached_m:.0f} m ({state}; localized "
            f"{s['localized_fraction'] * 100:.0f} %; weak {_intervals(weak_m)})",
            flush=True,
        )
        for t in tols:
            sc = score_stretches(f.stretches, weak_m, reached_m, tolerance_m=t)
            for k in totals[t]:
                totals[t][k] += getattr(sc, k)
            print(
                f"  {preset} {'strict' if t == 0 else f'within {t:g} m'}: scored {sc.scored} "
                f"stretches: repeat-weak {sc.hits + sc.misses}, flagged {sc.hits}; repeat-good "
                f"{sc.false_alarms + sc.correct_good}, flagged {sc.false_alarms}"
                + (f" (+{sc.near} next to a weak interval)" if sc.near else "")
                + f" -> hit rate {_pct(sc.hit_rate)}, false alarms {_pct(sc.false_alarm_rate)}",
                flush=True,
            )
        print(f"  (build {t_build:.0f} s, repeat {t_rep:.0f} s, forecast -> "
              f"{forecast_dir(site, 'default')})", flush=True)  # fmt: skip
    for t in tols:
        c = totals[t]
        n_w, n_g = c["hits"] + c["misses"], c["false_alarms"] + c["correct_good"]
        print(
            f"all {'strict' if t == 0 else f'within {t:g} m'}: hit rate "
            f"{_pct(c['hits'] / n_w if n_w else None)} ({c['hits']}/{n_w}), false alarms "
            f"{_pct(c['false_alarms'] / n_g if n_g else None)} ({c['false_alarms']}/{n_g})"
        )
    print(f"sites and forecasts: {out}")


if __name__ == "__main__":
    main()
