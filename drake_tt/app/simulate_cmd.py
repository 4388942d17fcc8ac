"""``drake-tt simulate``: one ball's flight and bounces, with an optional moving racket."""

from __future__ import annotations

import argparse
import math

import numpy as np

from drake_tt.app import common
from drake_tt.app.common import MAX_DISTANCE, UsageError
from drake_tt.robot.cell import load_cell


def add_parser(sub) -> None:
    from drake_tt.core.params import MAX_RACKET_SPEED

    parser = sub.add_parser(
        "simulate",
        help="simulate one ball (flight, bounces, optional moving racket)",
        description="Simulate one ball from an initial state. Units: m, m/s, rad/s.",
    )
    common.add_ball_state(parser)
    parser.add_argument(
        "--duration",
        type=common.number(60.0),
        default=2.0,
        metavar="S",
        help="simulated seconds (default 2; the run ends earlier at the net, the floor, or "
        "at rest on the table)",
    )
    parser.add_argument(
        "--sample-rate",
        type=common.number(100000.0),
        default=1000.0,
        metavar="HZ",
        help="trajectory samples per second (default 1000)",
    )
    parser.add_argument(
        "--racket-position",
        type=common.vector(3, MAX_DISTANCE, "distance from the table's centre", "m"),
        metavar="X,Y,Z",
        help="blade centre at --racket-time (default t = 0); the racket moves at --racket-velocity",
    )
    parser.add_argument(
        "--racket-normal",
        type=common.vector(3),
        metavar="NX,NY,NZ",
        help="face normal (pointing at the ball); required with --racket-position",
    )
    parser.add_argument(
        "--racket-velocity",
        type=common.vector(3, MAX_RACKET_SPEED, "racket speed", "m/s"),
        default=np.zeros(3),
        metavar="VX,VY,VZ",
        help=f"constant racket velocity in m/s (default 0; at most {MAX_RACKET_SPEED:g})",
    )
    parser.add_argument(
        "--racket-time",
        type=common.number(60.0, zero_allowed=True),
        default=0.0,
        metavar="T",
        help="the time at which the racket passes --racket-position (default 0); with a "
        "plan's hit time, its racket position, normal and velocity replay the plan's hit",
    )
    common.add_common(parser)


def run(args: argparse.Namespace) -> int:
    from drake_tt.core.params import load_params
    from drake_tt.core.physics import frame_from_normal
    from drake_tt.sim.simulator import (
        RacketState,
        simulate_ball,
        validate_racket_start,
        validate_sampling,
    )

    params = load_params(args.params)
    cell = load_cell(args.cell)
    racket = None
    if args.racket_position is not None or args.racket_normal is not None:
        if args.racket_position is None or args.racket_normal is None:
            raise UsageError("--racket-position and --racket-normal go together")
        size = math.hypot(*args.racket_normal)
        if size < 1e-9:
            raise UsageError("--racket-normal must not be the zero vector")
        racket = RacketState(
            position=args.racket_position - args.racket_time * args.racket_velocity,
            rotation=frame_from_normal(args.racket_normal / size),
            velocity=args.racket_velocity,
        )
    elif args.racket_time != 0.0:
        raise UsageError("--racket-time needs --racket-position and --racket-normal")
    state = common.checked_ball_state(args, params)
    if racket is not None:
        try:
            validate_racket_start(state, racket, params)
        except ValueError as err:
            message = str(err).removeprefix("racket: ")
            raise UsageError(f"--racket-position: {message}") from None
    try:
        validate_sampling(args.duration, args.sample_rate)
    except ValueError as err:
        raise UsageError(f"--duration/--sample-rate: {err}") from None
    common.check_outputs(args)
    run = simulate_ball(state, params, args.duration, racket=racket, sample_rate=args.sample_rate)
    if args.html or args.meshcat:
        from drake_tt.output.visualization import write_ball_replay

        meshcat = write_ball_replay(args.html, params, run, free_racket=racket, cell=cell)
        if args.html and args.json != "-":
            print(f"wrote replay {args.html}")
    if args.json:
        from drake_tt.output.serialize import ball_run_json

        common.write_json(args.json, ball_run_json(run))
    if args.json != "-":
        print(
            f"simulated {run.time[-1]:.3f} s in {run.wall_time_s * 1e3:.1f} ms "
            f"({run.steps} steps); ended by {run.end}"
        )
        for e in run.events:
            print(
                f"  {e.time:8.4f} s  {e.kind:<6} {e.detail:<7} at "
                f"({e.position[0]:+.3f}, {e.position[1]:+.3f}, {e.position[2]:+.3f}) m  "
                f"v {np.round(e.velocity_before, 3).tolist()} -> "
                f"{np.round(e.velocity_after, 3).tolist()} m/s"
            )
    if args.meshcat:
        common.serve_until_interrupted(meshcat)
    return 0
