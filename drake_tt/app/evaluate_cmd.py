"""``drake-tt evaluate``: many real shots planned and played in closed loop on Ray."""

from __future__ import annotations

import argparse
import os
import sys

import numpy as np

from drake_tt.app import common
from drake_tt.app.common import UsageError
from drake_tt.robot.cell import load_cell


def add_parser(sub) -> None:
    parser = sub.add_parser(
        "evaluate",
        help="plan and play many real shots in closed loop on Ray (local or a cluster)",
        description=(
            "Plans and plays each shot of a data file in closed loop on Ray: a local Ray "
            "started by the command (--workers), or an existing cluster (--address). "
            "Results stream to OUT/results.jsonl; a re-run with the same --out resumes. "
            "Needs Ray: pip install 'drake_tt[cluster]'."
        ),
    )
    parser.add_argument(
        "--data",
        default=None,
        metavar="FILE|SET",
        help="shots: a shipped set by name (rallies, serves) or a JSON file in the layout of "
        "data/deepmind_rallies.json",
    )
    parser.add_argument(
        "--sample",
        type=int,
        default=None,
        metavar="N",
        help="a seeded sample of N shots (default: all)",
    )
    parser.add_argument(
        "--seed", type=int, default=2025, help="the sample's seed, in [0, 2^63 - 1] (default 2025)"
    )
    parser.add_argument(
        "--target",
        type=common.vector(2),
        default=np.array([0.9, 0.0]),
        metavar="X,Y",
        help="landing point, m (default 0.9,0)",
    )
    parser.add_argument(
        "--time",
        type=common.number(5.0),
        default=0.45,
        metavar="T",
        help="flight time from the hit to the landing, s (default 0.45)",
    )
    parser.add_argument(
        "--noise-mm",
        type=float,
        default=None,
        metavar="MM",
        help="shots: > 0 plays through the player loop with this camera noise (default 0: "
        "perfect information); rallies: each robot's camera noise (default 3; 0 is an exact "
        "camera, without latency or dropouts)",
    )
    rallies = parser.add_argument_group(
        "rallies", "instead of --data: rallies between two robots from seeded real serves"
    )
    rallies.add_argument(
        "--rallies",
        type=int,
        default=None,
        metavar="N",
        help="play N rallies (data/deepmind_serves.json sampled with --seed); results in "
        "OUT/rallies.jsonl, OUT/rally_summary.json and .png",
    )
    rallies.add_argument(
        "--scenario",
        default=None,
        metavar="NAME|FILE",
        help="the rallies' world (default rally_kr6_rail)",
    )
    rallies.add_argument(
        "--max-shots", type=int, default=50, metavar="N", help="a rally's most shots (default 50)"
    )
    rallies.add_argument(
        "--reality",
        action="store_true",
        help="every racket and table bounce carries the measured errors",
    )
    rallies.add_argument(
        "--target-strategy",
        choices=("center", "auto"),
        default="center",
        help="where the robots aim (as drake-tt rally; default center)",
    )
    parser.add_argument(
        "--compute-ms",
        type=float,
        default=None,
        metavar="MS",
        help="with --noise-mm: the compute time each plan is charged, 0 to 1000 ms "
        "(default: each plan's measured wall time)",
    )
    parser.add_argument("--out", required=True, metavar="DIR", help="output folder")
    parser.add_argument("--workers", type=int, default=2, help="local Ray workers (default 2)")
    parser.add_argument(
        "--address", default=None, help="an existing Ray cluster's address (ray start --head ...)"
    )
    parser.add_argument(
        "--retries", type=int, default=2, help="retries of a shot whose worker died (default 2)"
    )
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    common.add_cell(parser)
    common.add_params(parser)


# The flag of each EvaluateConfig field, for the library's errors.
FLAGS = {
    "data": "--data",
    "out": "--out",
    "sample": "--sample",
    "seed": "--seed",
    "cell": "--cell",
    "target": "--target",
    "flight_time": "--time",
    "noise_m": "--noise-mm",
    "compute_s": "--compute-ms",
    "params": "--params",
    "workers": "--workers",
    "address": "--address",
    "retries": "--retries",
}


# The flag of each RallyRunConfig field a library error may name (the CLI checks the
# numbers in their units first).
RALLY_FLAGS = {
    "out": "--out", "address": "--address", "strategy": "--target-strategy",
    "rallies": "--rallies",
}  # fmt: skip


def _compute_s(args: argparse.Namespace) -> float | None:
    """--compute-ms in seconds, checked against the player's range."""
    compute_s = None if args.compute_ms is None else args.compute_ms * 1e-3
    if compute_s is not None:
        from drake_tt.control.player import PlayerConfig, PlayerConfigError

        try:
            PlayerConfig(compute_s=compute_s)
        except PlayerConfigError as err:
            raise UsageError(
                f"--compute-ms {args.compute_ms:.12g} is outside [0, {err.high * 1e3:g}] ms"
            ) from None
    return compute_s


def run(args: argparse.Namespace) -> int:
    from drake_tt.core.params import load_params
    from drake_tt.evaluation.real_shots import MAX_SEED, SETS

    params = load_params(args.params)  # a bad file is one line here, not in every worker
    if (args.data is None) == (args.rallies is None):
        raise UsageError("--data or --rallies: give one (shots from a data file, or rallies)")
    if args.rallies is not None:
        return _run_rallies(args)
    given = [f for f, v, d in (("--scenario", args.scenario, None), ("--max-shots",
             args.max_shots, 50), ("--reality", args.reality, False),
             ("--target-strategy", args.target_strategy, "center")) if v != d]  # fmt: skip
    if given:
        raise UsageError(f"{given[0]}: only with --rallies")
    args.noise_mm = 0.0 if args.noise_mm is None else args.noise_mm
    load_cell(args.cell)
    common.check_target(args.target, params)
    if args.data not in SETS and not os.path.isfile(args.data):
        raise UsageError(
            f"--data: {args.data!r} is neither a file nor a shipped set ({', '.join(SETS)})"
        )
    for name, value, lo, hi in (
        ("--workers", args.workers, 1, 512),
        ("--retries", args.retries, 0, 20),
        ("--seed", args.seed, 0, MAX_SEED),
    ):
        if not lo <= value <= hi:
            raise UsageError(f"{name} {value} is outside [{lo}, {hi}]")
    if args.sample is not None and args.sample < 1:
        raise UsageError(f"--sample {args.sample} is outside [1, all shots]")
    if not (0.0 <= args.noise_mm <= 100.0):
        raise UsageError(f"--noise-mm {args.noise_mm:g} is outside [0, 100] mm")
    compute_s = _compute_s(args)
    try:
        import ray  # noqa: F401
    except ImportError:
        raise UsageError("evaluate needs Ray: pip install 'drake_tt[cluster]'") from None
    from drake_tt.evaluation.evaluate import EvaluateConfig, EvaluateError, evaluate

    if not args.out.strip():
        raise UsageError("--out: the folder is empty; give a folder to write the run into")
    config = EvaluateConfig(
        data=args.data, out=args.out, sample=args.sample, seed=args.seed,
        cell=args.cell or "kr6", target=tuple(float(v) for v in args.target),
        flight_time=args.time, noise_m=args.noise_mm * 1e-3, compute_s=compute_s,
        params=args.params,
        workers=args.workers, address=args.address, retries=args.retries,
    )  # fmt: skip
    try:
        summary = evaluate(config, progress=not args.no_progress)
    except EvaluateError as err:
        flag = FLAGS.get(err.parameter, err.parameter)
        raise UsageError(f"{flag}: {err.detail}") from None
    rate = summary["legal_rate_playable"]
    wrote = f"{args.out}/summary.json" + (" and summary.png" if summary["plot"] else "")
    print(
        f"evaluate: {summary['shots']} shots in {args.out}/results.jsonl ({summary['played_now']} "
        f"played now, {summary['errors']} errors); legal returns {summary['legal']} "
        f"({'-' if rate is None else f'{rate:.1%}'} of the playable); wrote {wrote}"
    )
    if summary.get("interrupted"):
        return 130
    every = summary["shots"] > 0 and summary["errors"] == summary["shots"]
    if every or (summary["played_now"] and summary["errors_now"] == summary["played_now"]):
        print(
            f"drake-tt: error: every shot played failed with an error (first reason: "
            f"{next(iter(summary['failure_reasons']), '?')}); see {args.out}/results.jsonl",
            file=sys.stderr,
        )
        return 1
    return 0


def _run_rallies(args: argparse.Namespace) -> int:
    from drake_tt.evaluation.evaluate import EvaluateError
    from drake_tt.evaluation.rallies import MAX_RALLIES, RallyRunConfig, evaluate_rallies
    from drake_tt.evaluation.real_shots import MAX_SEED
    from drake_tt.robot.world import load_scenario

    if args.cell is not None:
        raise UsageError("--cell: not with --rallies (the scenario names the robots' cells)")
    for flag, given in (
        ("--sample", args.sample is not None),
        ("--target", list(args.target) != [0.9, 0.0]),
        ("--time", args.time != 0.45),
    ):
        if given:
            raise UsageError(f"{flag}: only with --data (a rally's robots choose their targets)")
    # The world is built here once, as every worker will: a scenario whose models do not
    # load is refused before Ray starts.
    from pydrake.systems.framework import DiagramBuilder

    from drake_tt.robot.world import add_world

    add_world(DiagramBuilder(), load_scenario(args.scenario))
    for name, value, lo, hi in (
        ("--rallies", args.rallies, 1, MAX_RALLIES),
        ("--max-shots", args.max_shots, 1, 1000),
        ("--workers", args.workers, 1, 512),
        ("--retries", args.retries, 0, 20),
        ("--seed", args.seed, 0, MAX_SEED),
    ):
        if not lo <= value <= hi:
            raise UsageError(f"{name} {value} is outside [{lo}, {hi}]")
    noise_mm = 3.0 if args.noise_mm is None else args.noise_mm
    if not (0.0 <= noise_mm <= 100.0):
        raise UsageError(f"--noise-mm {noise_mm:g} is outside [0, 100] mm")
    compute_s = _compute_s(args)
    if not args.out.strip():
        raise UsageError("--out: the folder is empty; give a folder to write the run into")
    try:
        import ray  # noqa: F401
    except ImportError:
        raise UsageError("evaluate needs Ray: pip install 'drake_tt[cluster]'") from None
    exact = noise_mm == 0.0
    config = RallyRunConfig(
        out=args.out, rallies=args.rallies, seed=args.seed, scenario=args.scenario,
        noise_m=noise_mm * 1e-3, latency_s=0.0 if exact else 0.02,
        dropout=0.0 if exact else 0.02, compute_s=compute_s, reality=args.reality,
        strategy=args.target_strategy, max_shots=args.max_shots, params=args.params,
        workers=args.workers, address=args.address, retries=args.retries,
    )  # fmt: skip
    try:
        summary = evaluate_rallies(config, progress=not args.no_progress)
    except EvaluateError as err:
        flag = RALLY_FLAGS.get(err.parameter, err.parameter)
        raise UsageError(f"{flag}: {err.detail}") from None
    length = summary["length"]
    median = "-" if length["median"] is None else f"{length['median']:g}"
    mean = "-" if length["mean"] is None else f"{length['mean']:.1f}"
    ends = ", ".join(f"{k} {v}" for k, v in summary["ends"].items())
    print(
        f"evaluate: {summary['rallies']} rallies in {args.out}/rallies.jsonl "
        f"({summary['played_now']} played now, {summary['errors']} errors); length median "
        f"{median}, mean {mean} shots; ended by {ends or '-'}; wrote {args.out}/rally_summary.json"
    )
    if summary.get("interrupted"):
        return 130
    if summary["rallies"] and summary["errors"] == summary["rallies"]:
        print(f"drake-tt: error: every rally failed with an error (first reason: "
              f"{next(iter(summary['failure_reasons']), '?')})", file=sys.stderr)  # fmt: skip
        return 1
    return 0
