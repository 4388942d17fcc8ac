"""``drake-tt play``: one ball played by the player loop (camera, estimator, re-planning)."""

from __future__ import annotations

import argparse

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
            "spin with an extended Kalman filter, and re-plans its stroke while the arm "
            "moves. Exit status 0 when the arm struck the ball and the return landed "
            "legally; 1 otherwise; 2 for bad input."
        ),
    )
    common.add_ball_state(parser)
    common.add_goal(parser)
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
        "--plan-once",
        action="store_true",
        help="plan once from the first confident estimate, never re-plan",
    )
    parser.add_argument("--seed", type=int, default=0, help="the camera's random seed")
    common.add_common(parser)


def run(args: argparse.Namespace) -> int:
    from drake_tt.control.player import PlayerConfig, PlayerConfigError, play
    from drake_tt.core.params import load_params
    from drake_tt.perception.camera import CameraConfig, CameraConfigError

    params = load_params(args.params)
    state = common.checked_ball_state(args, params)
    common.check_target(args.target, params)
    common.check_outputs(args)
    try:
        camera = CameraConfig(
            rate_hz=args.camera_rate, noise_m=args.noise_mm * 1e-3,
            latency_s=args.latency_ms * 1e-3, dropout=args.dropout, seed=args.seed,
        )  # fmt: skip
        config = PlayerConfig(replan_rate_hz=args.replan_rate, replan=not args.plan_once)
    except (CameraConfigError, PlayerConfigError) as err:
        raise UsageError(str(err)) from None
    cell = load_cell(args.cell)
    result = play(state, args.target, args.time, params, cell, camera, config)
    if args.json:
        from drake_tt.output.serialize import play_json

        common.write_json(args.json, play_json(result))
    meshcat = None
    if args.html or args.meshcat:
        from drake_tt.output.visualization import (
            SceneReplay,
            draw_player_overlay,
            start_meshcat,
        )

        meshcat = start_meshcat()
        replay = SceneReplay(meshcat, params, cell=cell)
        draw_player_overlay(meshcat, result)
        replay.record(result.ball, arm_positions=result.arm_positions)
        if args.html:
            with open(args.html, "w") as f:
                f.write(replay.html())
    if args.json != "-":
        times = [r.solve_time_s for r in result.replans]
        print(
            f"camera: {camera.rate_hz:g} Hz, σ {camera.noise_m * 1e3:g} mm, latency "
            f"{camera.latency_s * 1e3:g} ms, dropout {camera.dropout:g}; "
            f"{len(result.detections)} detections"
        )
        if times:
            print(
                f"planner: {len(times)} re-plans, solve median {np.median(times) * 1e3:.1f} ms, "
                f"max {np.max(times) * 1e3:.1f} ms; last: {result.replans[-1].status}"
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
        verdict = "ok" if result.ok else "not returned"
        print(f"play: {verdict}: {result.message}; landed at {where}{err}")
        if args.html:
            print(f"wrote replay {args.html}")
    if args.meshcat and meshcat is not None:
        common.serve_until_interrupted(meshcat)
    return 0 if result.ok else 1
