"""``drake-tt play``: one ball played by the player loop (camera, estimator, re-planning)."""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time

import numpy as np

from drake_tt.app import common
from drake_tt.app.common import UsageError
from drake_tt.robot.cell import load_cell


def add_parser(sub) -> None:
    parser = sub.add_parser(
        "play",
        help="the player loop: a noisy camera, the ball and spin estimator, re-planning",
        description=(
            "Plays one incoming ball with the player loop: the robot sees the ball only "
            "through a simulated camera (noise, latency, dropouts), estimates its state and "
            "spin (a Kalman filter re-anchored by least-squares fits), and re-plans its stroke "
            "while the arm moves, each plan taking effect only after its compute time. Exit "
            "status 0 when the arm struck the ball and the return landed legally; 1 otherwise; "
            "2 for bad input."
        ),
    )
    common.add_ball_state(parser)
    common.add_goal(parser, auto=True)
    add_camera_and_planner(parser)
    parser.add_argument(
        "--plan-once",
        action="store_true",
        help="plan once from the first confident estimate, never re-plan",
    )
    parser.add_argument(
        "--seed", type=int, default=0, help="the camera's random seed, 0 to 2^32 - 1 (default 0)"
    )
    parser.add_argument(
        "--plot",
        metavar="FILE.png",
        help="write a figure: the estimate (±1σ) against the truth, and the re-plans over time",
    )
    parser.add_argument(
        "--robust-estimate",
        action="store_true",
        help="the robust margins count the estimate's covariance too (carried to the hit); "
        "off by default: measured on real shots, the plans then move as the estimate "
        "sharpens and fewer returns are legal (docs/robust.md)",
    )
    parser.add_argument(
        "--reality",
        action="store_true",
        help="the simulated racket and table carry the measured errors: each hit adds a "
        "residual resampled from the shipped bounces, each table bounce draws its "
        "restitution in [0.93, 0.94] (seeded by --seed)",
    )
    parser.add_argument(
        "--no-progress",
        action="store_true",
        help="no progress bar (it goes to standard error, over simulated time)",
    )
    common.add_robust(parser)
    common.add_common(parser)


def add_camera_and_planner(parser) -> None:
    """The camera's and the planner's options of the player loop (``play``, ``rally``)."""
    parser.add_argument(
        "--noise-mm",
        type=float,
        default=3.0,
        metavar="MM",
        help="camera noise σ per axis, mm (default 3)",
    )
    parser.add_argument(
        "--camera-rate",
        type=float,
        default=150.0,
        metavar="HZ",
        help="camera frame rate, Hz (default 150)",
    )
    parser.add_argument(
        "--latency-ms",
        type=float,
        default=20.0,
        metavar="MS",
        help="camera latency, ms (default 20)",
    )
    parser.add_argument(
        "--dropout",
        type=float,
        default=0.02,
        metavar="P",
        help="probability that a frame has no detection (default 0.02)",
    )
    parser.add_argument(
        "--replan-rate",
        type=float,
        default=50.0,
        metavar="HZ",
        help="re-plans per second once the estimate is confident (default 50)",
    )
    parser.add_argument(
        "--compute-ms",
        type=float,
        default=None,
        metavar="MS",
        help="the compute time each plan is charged before its stroke takes effect, 0 to "
        "1000 ms (default: each plan's measured wall time)",
    )


def camera_and_config(args, replan: bool = True):
    """(CameraConfig, PlayerConfig) of those options and --seed, each bad value one line
    in the flag's words and units."""
    from drake_tt.control.player import PlayerConfig, PlayerConfigError
    from drake_tt.perception.camera import CameraConfig, CameraConfigError

    try:
        camera = CameraConfig(
            rate_hz=args.camera_rate, noise_m=args.noise_mm * 1e-3,
            latency_s=args.latency_ms * 1e-3, dropout=args.dropout, seed=args.seed,
        )  # fmt: skip
        config = PlayerConfig(
            replan_rate_hz=args.replan_rate, replan=replan,
            compute_s=None if args.compute_ms is None else args.compute_ms * 1e-3,
        )  # fmt: skip
    except (CameraConfigError, PlayerConfigError) as err:
        raise _flag_error(err) from None
    return camera, config


def reality_and_replay(args, params, live_note: str):
    """The simulator's measured errors of --reality (seeded by --seed; None without it)
    and the Meshcat replay of --html / --meshcat (None without them; a live one waits
    for a browser first)."""
    reality = None
    if args.reality:
        from drake_tt.planning.robust import measured_reality

        reality = measured_reality(params).with_seed(args.seed)
    replay = None
    if args.html or args.meshcat:
        from drake_tt.output.visualization import LiveReplay, start_meshcat

        replay = LiveReplay(start_meshcat(), params, live=bool(args.meshcat))
        if args.meshcat:
            common.wait_for_browser(replay.meshcat, live_note)
    return reality, replay


PROGRESS_LINE_S = 2.0  # s of wall time between progress lines when not on a terminal

# A CameraConfig or PlayerConfig field -> (its flag, the flag's unit per the field's, unit).
FLAGS = {
    "rate_hz": ("--camera-rate", 1.0, "Hz"),
    "noise_m": ("--noise-mm", 1e3, "mm"),
    "latency_s": ("--latency-ms", 1e3, "ms"),
    "dropout": ("--dropout", 1.0, ""),
    "seed": ("--seed", 1, ""),
    "replan_rate_hz": ("--replan-rate", 1.0, "Hz"),
    "compute_s": ("--compute-ms", 1e3, "ms"),
}


def _flag_error(err) -> UsageError:
    """The library's error (naming a field, in its units) in the flag's words and units."""
    flag, scale, unit = FLAGS[err.parameter]

    def fmt(x):
        # %g keeps 6 digits: 1000.001 would read as 1000, inside the range it breaks.
        return str(x) if isinstance(x, int) else f"{x * scale:.12g}"

    value = err.value if isinstance(err.value, (int, float)) else None
    shown = fmt(value) if value is not None else repr(err.value)
    allowed = f"[{fmt(err.low)}, {fmt(err.high)}] {unit}".rstrip()
    return UsageError(f"{flag} {shown} is outside {allowed}")


class _Progress:
    """Progress over the run's simulated time on standard error (never on standard
    output): a tqdm bar on a terminal, else a line every PROGRESS_LINE_S of wall time.
    The total is the run's planned end, unknown until the first stroke."""

    def __init__(self, disabled: bool):
        from tqdm import tqdm

        self._disabled, self._terminal = disabled, sys.stderr.isatty()
        self._started = self._last = time.perf_counter()
        self._bar = None
        if not disabled and self._terminal:
            self._bar = tqdm(
                total=None, desc="play", unit="s", file=sys.stderr,
                bar_format="{desc}: {n:.2f} of {total_fmt} s simulated, {elapsed} elapsed",
            )  # fmt: skip

    def update(self, t: float, end: float | None) -> None:
        if self._bar is not None:
            if end is not None:
                self._bar.total = round(end, 2)
            self._bar.n = round(t, 2)
            self._bar.refresh()
        elif not self._disabled and time.perf_counter() - self._last >= PROGRESS_LINE_S:
            self._last = time.perf_counter()
            total = f"{end:.2f}" if end is not None else "?"
            elapsed = self._last - self._started
            print(f"play: {t:.2f} of {total} s simulated, {elapsed:.0f} s elapsed",
                  file=sys.stderr, flush=True)  # fmt: skip

    def __enter__(self) -> _Progress:
        return self

    def __exit__(self, *exc) -> None:
        if self._bar is not None:
            self._bar.close()


def run(args: argparse.Namespace) -> int:
    from drake_tt.control.player import play
    from drake_tt.core.params import load_params
    from drake_tt.planning.ball_program import BallRequest

    params = load_params(args.params)
    state = common.checked_ball_state(args, params)
    from drake_tt.planning.target_types import PLAYER_GRID

    target, flight_time, auto_target = common.goal(args, params, grid=PLAYER_GRID)
    robust = common.robust_options(args)
    if robust is not None:
        robust = dataclasses.replace(robust, request_covariance=args.robust_estimate)
    elif args.robust_estimate:
        raise UsageError("--robust-estimate: only with --robust")
    if target is None and robust is None:
        raise UsageError("--target auto: the choice needs the robust margins (drop --no-robust)")
    common.check_outputs(args)
    common.check_writable(args.plot, "--plot")
    if args.plot is not None:
        import os

        kinds = (".png", ".pdf", ".svg")
        if os.path.splitext(args.plot)[1].lower() not in kinds:
            raise UsageError(
                f"--plot {args.plot!r}: the file's extension must be one of {', '.join(kinds)}"
            )
    camera, config = camera_and_config(args, replan=not args.plan_once)
    cell = load_cell(args.cell)
    from drake_tt.planning.ball_types import PlannerOptions

    options = PlannerOptions.for_cell(cell, robust=robust, auto_target=auto_target)
    reality, replay = reality_and_replay(args, params, "the player is drawn live")
    with _Progress(disabled=args.no_progress) as progress:
        request = BallRequest(state, target, flight_time)
        result = play(
            request, params, cell, camera, config, progress=progress.update,
            view=None if replay is None else replay.view, options=options, reality=reality,
        )  # fmt: skip
    if args.plot:
        from drake_tt.output.plots import plot_play

        plot_play(result, args.plot)
    if args.json:
        from drake_tt.output.serialize import play_json

        common.write_json(args.json, play_json(result))
    meshcat = None
    if replay is not None:
        from drake_tt.output.visualization import draw_player_overlay

        meshcat = replay.meshcat
        draw_player_overlay(meshcat, result, params)
        replay.finish(result.ball)
        if args.html:
            with open(args.html, "w") as f:
                f.write(replay.html())
    if args.json != "-":
        times = [r.solve_time_s for r in result.replans]
        critical = [r.critical_s for r in result.replans if r.critical_s is not None]
        checks = [r.check_s for r in result.replans if r.check_s is not None]
        print(
            f"camera: {camera.rate_hz:g} Hz, σ {camera.noise_m * 1e3:g} mm, latency "
            f"{camera.latency_s * 1e3:g} ms, dropout {camera.dropout:g}; "
            f"{len(result.detections)} detections"
        )
        if times:
            timing = (
                f"critical path median {np.median(critical) * 1e3:.1f} ms, max "
                f"{np.max(critical) * 1e3:.1f} ms"
                if critical
                else f"solve median {np.median(times) * 1e3:.1f} ms"
            )
            if checks:
                timing += f"; check beside it median {np.median(checks) * 1e3:.1f} ms"
            print(f"planner: {len(times)} re-plans, {timing}; last: {result.replans[-1].status}")
            budget = config.compute_s
            charged = "measured" if budget is None else f"budget {budget * 1e3:g} ms"
            overruns = sum(r.overran for r in result.replans)
            taken = sum(r.handed_over for r in result.replans)
            dropped = sum(r.dropped for r in result.replans)
            print(
                f"compute charged: {charged}; {_count(taken, 'stroke')} taken over, "
                f"{_count(dropped, 'plan')} dropped"
                + ("" if budget is None else f", {overruns} over budget")
            )
        if result.spin_error_at_hit is not None:
            print(
                f"spin at the hit: estimated {np.round(result.spin_at_hit, 1).tolist()}, true "
                f"{np.round(result.spin_true, 1).tolist()} rad/s "
                f"({result.spin_error_at_hit:.1%} error)"
            )
        where = (
            np.round(result.landing.position[0:2], 3).tolist()
            if result.landing is not None
            else None
        )
        err = f", {result.landing_error_m * 1e3:.0f} mm from the target" if where else ""
        common.print_choice(result.target_choice)
        if result.ball_plan is not None:
            common.print_robust(result.ball_plan)
        verdict = "ok" if result.ok else "not returned"
        print(f"play: {verdict}: {result.message}; landed at {where}{err}")
        if args.html:
            print(f"wrote replay {args.html}")
        if args.plot:
            print(f"wrote figure {args.plot}")
    if args.meshcat and meshcat is not None:
        common.serve_until_interrupted(
            meshcat, "the recording plays at real time; Animations > timeScale slows it"
        )
    return 0 if result.ok else 1


def _count(n: int, noun: str) -> str:
    return f"{n} {noun}" + ("" if n == 1 else "s")
