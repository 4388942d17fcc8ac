"""``drake-tt demo``: the report's topspin/backspin experiment."""

from __future__ import annotations

import argparse

from drake_tt.app import common
from drake_tt.app.common import UsageError
from drake_tt.robot.cell import load_cell


def add_parser(sub) -> None:
    parser = sub.add_parser(
        "demo",
        help="the report's experiment: topspin and backspin returned to the same target",
        description=(
            "Plans and simulates the report's experiment (§IV-B): the same incoming ball with "
            "topspin and with backspin, returned to the same target in the same time. "
            "Prints a table and writes replays, plots and JSON into --out."
        ),
    )
    parser.add_argument("--out", default="out/demo", metavar="DIR", help="output folder")
    common.add_params(parser)
    common.add_cell(parser)
    parser.add_argument("--solver", choices=["snopt", "ipopt"], default="snopt")


def run(args: argparse.Namespace) -> int:
    import os

    from drake_tt.core.params import load_params
    from drake_tt.evaluation.experiments import print_spin_table, run_spin_experiment

    params = load_params(args.params)
    try:
        os.makedirs(args.out, exist_ok=True)
    except OSError as err:
        raise UsageError(f"--out: cannot create {args.out!r}: {err.strerror}") from None
    result = run_spin_experiment(args.out, params, solver=args.solver, cell=load_cell(args.cell))
    print_spin_table(result)
    return 0 if result["holds"] and all(r["ok"] for r in result["rows"]) else 1
