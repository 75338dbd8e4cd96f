"""``virtr evaluate``: lateral path-tracking error of a route's repeats, tables, plots, report."""

from __future__ import annotations

import argparse
from pathlib import Path


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``evaluate`` to the top-level parser."""
    p = sub.add_parser(
        "evaluate",
        help="evaluate repeats: T&R-estimated and measured lateral error, markers, report",
        description=(
            "For every run under SITE/runs/ROUTE: the T&R-estimated lateral error (the robot's "
            "own estimates against the teach path), the measured lateral error (twin truth "
            "against the teach path mapped into the true world), the error at each ground "
            "marking and the repeat-to-repeat deviation; writes Table II / Table I (Markdown, "
            "CSV, JSON), plots, evaluation.json and a self-contained report.html."
        ),
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    p.add_argument("--site", type=Path, required=True, help="site folder")
    p.add_argument(
        "--route",
        action="append",
        required=True,
        help="route to evaluate (repeatable); ROUTE=LABEL puts it in the tables as LABEL "
        "(e.g. an LT&R and a virtual route of the same path under one label)",
    )
    p.add_argument("--markers", action="store_true", help="fail if the site has no markings")
    p.add_argument("--out", type=Path, default=None, help="output folder (default SITE/evaluation)")
    p.set_defaults(func=run_evaluate_cmd)


def run_evaluate_cmd(args: argparse.Namespace) -> int:
    """Parse -> evaluate_route per route -> write_evaluation -> print Table II."""
    from virtr.evaluate.outputs import tables, write_evaluation
    from virtr.evaluate.runs import evaluate_route

    evals = []
    for spec in args.route:
        route, _, label = spec.partition("=")
        evals.append(evaluate_route(args.site, route, label or None, args.markers))
    out = args.out or args.site / "evaluation"
    report = write_evaluation(evals, out, title=f"virtr evaluation of {args.site.name}")
    print(tables(evals)[0].to_text())
    print(f"report: {report}")
    return 0
