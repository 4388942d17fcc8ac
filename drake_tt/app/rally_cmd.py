"""``drake-tt rally``: two robots play each other from a real serve or a launcher ball."""

from __future__ import annotations

import argparse
import dataclasses
import sys

import numpy as np

from drake_tt.app import common, play_cmd
from drake_tt.app.common import UsageError
from drake_tt.robot.cell import CellError

# The launcher's ball: leaves the far end towards the near robot with topspin, to bounce
# on the near half (the report's rally ball).
LAUNCHER_BALL = (1.2, 0.1, 0.3, -4.5, 0.0, 1.5, 0.0, -60.0, 0.0)
SERVE_CHOICES = "N|random|launcher"


def add_parser(sub) -> None:
    parser = sub.add_parser(
        "rally",
        help="two robots play each other: one ball, both arms, one clock",
        description=(
            "Two robots, one at each end of the table, play a rally from a real serve "
            "(data/deepmind_serves.json) or a launcher ball. Each has its own camera, "
            "estimator and planner (the player loop, every plan charged its compute time); "
            "one simulated ball carries each return to the other robot. The rally ends at "
            "the first fault (net, out, a second bounce, a miss, the wrong side, a volley, "
            "a double hit) or at --max-shots. Exit status 0 when --max-shots were played, "
            "1 when a fault ended the rally first, 2 for bad input."
        ),
    )
    parser.add_argument(
        "--scenario",
        metavar="NAME|FILE",
        default=None,
        help="the world: a shipped scenario (default rally_kr6_rail) or a scenario YAML "
        "file (model directives and the robots' cells)",
    )
    parser.add_argument(
        "--cells",
        metavar="NEAR,FAR",
        default=None,
        help="instead of --scenario: two cells (shipped names or YAML files), the first at "
        "the near end, the second at the far end (the same cell serves either end)",
    )
    parser.add_argument(
        "--serve",
        default="random",
        metavar=SERVE_CHOICES,
        help="the first ball: a real serve's record number, a random one (by --seed, among "
        "the serves legal under the model), or 'launcher' (a topspin ball launched from the "
        "far end; default random)",
    )
    parser.add_argument(
        "--max-shots",
        type=int,
        default=50,
        metavar="N",
        help="end the rally without fault once N shots have landed, 1 to 1000 (default 50)",
    )
    parser.add_argument(
        "--target-strategy",
        choices=("center", "auto", "fixed"),
        default="center",
        help="where the robots aim: 'center' the middle of the other half, the flight time "
        "chosen for the most probable legal return (two robots keeping the ball in play; the "
        "default), 'auto' the player's choice (probably legal and hard to reach: a match), "
        "'fixed' --target and --time (in the striker's own frame)",
    )
    parser.add_argument(
        "--target",
        type=common.vector(2),
        default=None,
        metavar="X,Y",
        help="with --target-strategy fixed: the landing point on the other half (x > 0), "
        "in the striker's frame, m",
    )
    parser.add_argument(
        "--time",
        type=common.number(5.0),
        default=None,
        metavar="T",
        help="with --target-strategy fixed: the flight time from the hit to the landing, s",
    )
    play_cmd.add_camera_and_planner(parser)
    parser.add_argument(
        "--seed",
        type=int,
        default=0,
        help="the cameras' (far: seed + 1), the random serve's and the reality's seed, 0 "
        "to 2^32 - 1 (default 0)",
    )
    parser.add_argument(
        "--reality",
        action="store_true",
        help="every racket and table bounce carries the measured errors (as play --reality)",
    )
    parser.add_argument(
        "--plot",
        metavar="FILE.png",
        help="write a figure of the ball's path over the table, shot by shot",
    )
    parser.add_argument("--no-progress", action="store_true", help="no progress on stderr")
    common.add_robust(parser)
    common.add_params(parser)
    common.add_outputs(parser)


def _serve(text: str, seed: int):
    """(state, is a serve, record id) of --serve."""
    from drake_tt.evaluation.real_shots import load_shots

    if text == "launcher":
        return np.array(LAUNCHER_BALL), False, None
    serves = load_shots("serves")
    if text == "random":
        from drake_tt.evaluation.rallies import RallyRunConfig, legal_serves

        # The first serve of `evaluate --rallies --seed SEED`: the serves in the seed's
        # order, the first legal under the model (one that touches the net or misses a
        # half there would end the rally before it starts).
        (shot,), _ = legal_serves(RallyRunConfig(out="", rallies=1, seed=seed))
        return shot.state, True, shot.id
    try:
        number = int(text)
    except ValueError:
        raise UsageError(f"--serve {text!r}: must be {SERVE_CHOICES}") from None
    by_id = {s.id: s for s in serves}
    if number not in by_id:
        ids = sorted(by_id)
        raise UsageError(
            f"--serve {number}: no serve towards the near robot with that record number "
            f"(records {ids[0]} to {ids[-1]}, {len(ids)} of them)"
        )
    return by_id[number].state, True, number


def run(args: argparse.Namespace) -> int:
    from drake_tt.control.match import MAX_SHOTS, TargetStrategy, rally
    from drake_tt.core.params import load_params
    from drake_tt.robot.world import load_scenario, scenario_for_cells

    params = load_params(args.params)
    if not 1 <= args.max_shots <= MAX_SHOTS:
        raise UsageError(f"--max-shots {args.max_shots} is outside [1, {MAX_SHOTS}]")
    if not 0 <= args.seed < 2**32:
        raise UsageError(f"--seed {args.seed} is outside [0, 2^32 - 1]")
    strategy = TargetStrategy(args.target_strategy)
    target = None
    if strategy is TargetStrategy.FIXED:
        if args.target is None or args.time is None:
            raise UsageError("--target-strategy fixed: give --target X,Y and --time T")
        common.check_target(args.target, params)
        target = (args.target, args.time)
    else:
        for flag, value in (("--target", args.target), ("--time", args.time)):
            if value is not None:
                raise UsageError(f"{flag}: only with --target-strategy fixed")
    robust = common.robust_options(args)
    if robust is not None:
        robust = dataclasses.replace(robust, request_covariance=False)
    elif strategy is not TargetStrategy.FIXED:
        raise UsageError(
            f"--target-strategy {strategy}: the choice needs the robust margins (drop "
            "--no-robust, or aim with --target-strategy fixed)"
        )
    common.check_outputs(args)
    common.check_writable(args.plot, "--plot")
    if args.plot is not None and not args.plot.lower().endswith((".png", ".pdf", ".svg")):
        raise UsageError(f"--plot {args.plot!r}: the file's extension must be .png, .pdf or .svg")
    if args.cells is not None and args.scenario is not None:
        raise UsageError("--cells: not with --scenario (a scenario names its cells)")
    if args.cells is not None:
        names = args.cells.split(",")
        if len(names) != 2 or not all(names):
            raise UsageError(f"--cells {args.cells!r}: must be two cells, NEAR,FAR")
        try:
            scenario = scenario_for_cells(*names)
        except CellError as err:
            raise UsageError(f"--cells: {str(err).removeprefix('cell: ')}") from None
    else:
        scenario = load_scenario(args.scenario)
    ball, is_serve, serve_id = _serve(args.serve, args.seed)
    camera, config = play_cmd.camera_and_config(args)
    reality, replay = play_cmd.reality_and_replay(args, params, "the rally is drawn live")
    progress = _Progress(args.no_progress, args.max_shots)
    result = rally(
        ball, is_serve, params, scenario, camera, config, strategy=strategy, target=target,
        robust=robust, reality=reality, max_shots=args.max_shots,
        view=None if replay is None else replay.view, progress=progress.update,
        serve_id=serve_id,
    )  # fmt: skip
    progress.close()
    if args.plot:
        from drake_tt.output.plots import plot_rally

        plot_rally(result, params, args.plot)
    if args.json:
        from drake_tt.output.serialize import match_json

        common.write_json(args.json, match_json(result))
    if replay is not None:
        replay.finish(result.ball)
        if args.html:
            with open(args.html, "w") as f:
                f.write(replay.html())
    if args.json != "-":
        what = f"serve {serve_id}" if is_serve else "launcher ball"
        print(f"rally from {what}: {result.length} shots landed; {result.call.reason}")
        for shot in result.shots:
            landing = (shot.landing.position[0:2].round(2) + 0.0).tolist() if shot.landing else None
            p = shot.probability_legal
            p = "" if p is None else f", P(legal) {p:.3f}"
            verdict = {True: "in", False: "fault", None: "in flight"}[shot.legal]
            print(
                f"  shot {shot.index:2d} robot {shot.robot} at {shot.hit.time:6.3f} s: "
                f"landed {landing} ({verdict}){p}"
            )
        print(
            f"simulated {result.simulated_s:.2f} s in "
            f"{result.wall_time_s - result.setup_s:.1f} s ({result.real_time_factor:.2f}× real "
            f"time; {result.setup_s:.1f} s of set-up before)"
        )
        for path, what in ((args.json, "JSON"), (args.html, "replay"), (args.plot, "figure")):
            if path:
                print(f"wrote {what} {path}")
    if args.meshcat and replay is not None:
        common.serve_until_interrupted(replay.meshcat, "the recording plays at real time")
    return 0 if result.call.end.value == "max_shots" else 1


class _Progress:
    """Shots and simulated time on stderr (a line per shot when not on a terminal)."""

    def __init__(self, disabled: bool, max_shots: int):
        self._disabled, self._max, self._shots = disabled, max_shots, -1
        self._bar = None
        if not disabled and sys.stderr.isatty():
            from tqdm import tqdm

            self._bar = tqdm(total=max_shots, desc="rally", unit="shot", file=sys.stderr)

    def update(self, t: float, shots: int) -> None:
        if self._disabled or shots == self._shots:
            return
        self._shots = shots
        if self._bar is not None:
            self._bar.n = shots
            self._bar.set_postfix_str(f"{t:.1f} s simulated")
        else:
            print(f"rally: {shots} shots, {t:.1f} s simulated", file=sys.stderr, flush=True)

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()
