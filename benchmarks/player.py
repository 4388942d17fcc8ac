"""The player loop's benchmark (`python -m benchmarks.player`): a noisy camera, the ball
and spin estimator, re-planning while the arm moves.

1. Spin at the hit, the report's topspin / backspin / sidespin ball (150 rad/s), σ = 3 mm,
   five camera seeds each.
2. Real rally shots (the real-shot benchmark's seeded sample and target, the kr6 cell),
   those the perfect-information planner finds playable: legal returns with the default
   camera, re-planning and planning once from the first confident estimate.
3. The same shots against the camera's noise σ ∈ {0, 1, 3, 5, 10} mm.
4. The planner's time per re-plan against the camera period.

Writes benchmarks/results/player.json and player.png; ``--quick`` runs a few of each.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from benchmarks.common import stamp
from benchmarks.run import REAL_SHOT_FLIGHT_TIME, REAL_SHOT_TARGET, load_real_shots
from drake_tt.core.params import Params
from drake_tt.evaluation.scenarios import SPIN_EXPERIMENT_BALL, SPIN_EXPERIMENT_TARGET
from drake_tt.planning.ball_program import BallRequest

RESULTS = Path(__file__).resolve().parent / "results"
NOISES_MM = (0.0, 1.0, 3.0, 5.0, 10.0)
SPINS = {
    "topspin": (0.0, -150.0, 0.0),
    "backspin": (0.0, 150.0, 0.0),
    "sidespin": (0.0, 0.0, 150.0),
}


# This benchmark's committed figures were measured with thinking free (each stroke applied
# at the instant of its estimate); it keeps that mode, recorded in its result, until it is
# re-run with compute time charged (the player's default).
COMPUTE_S = 0.0


def _play_job(job):
    from drake_tt.control.player import PlayerConfig, play
    from drake_tt.perception.camera import CameraConfig

    state, target, flight_time, noise_mm, replanning, seed = job
    camera = CameraConfig(noise_m=noise_mm * 1e-3, seed=seed)
    request = BallRequest(state, target, flight_time)
    config = PlayerConfig(replan=replanning, compute_s=COMPUTE_S)
    result = play(request, Params(), camera=camera, config=config)
    return {
        "ok": result.ok,
        "message": result.message,
        "landing": None if result.landing is None else result.landing.position[0:2].tolist(),
        "landing_error_m": result.landing_error_m,
        "spin_error_at_hit": result.spin_error_at_hit,
        "spin_true": None if result.spin_true is None else result.spin_true.tolist(),
        "position_rmse_m": result.position_rmse_m,
        "replan_times_s": [r.solve_time_s for r in result.replans],
        "history": [
            (t, m[6:9].tolist(), s[6:9].tolist())
            for t, m, s in result.history
            if result.hit is None or t <= result.hit.time
        ],
        "wall_s": result.wall_time_s,
    }


def _playable(states) -> list[int]:
    """Indices of the shots the perfect-information planner (kr6) finds playable."""
    from drake_tt.planning.ball_program import PlannerOptions, plan_ball

    params, options, keep = Params(), PlannerOptions(), []
    for i, state in enumerate(states):
        plan = plan_ball(
            BallRequest(state, REAL_SHOT_TARGET, REAL_SHOT_FLIGHT_TIME), params, options=options
        )
        if plan.hit is not None and not plan.out_of_reach:
            keep.append(i)
    return keep


def _rate(rows) -> float | None:
    return sum(r["ok"] for r in rows) / len(rows) if rows else None


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.player", description=__doc__)
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("--shots", type=int, default=60, help="real shots sampled (seeded)")
    parser.add_argument("--sweep-shots", type=int, default=30, help="of those, in the noise sweep")
    parser.add_argument("--out", type=Path, default=None)
    args = parser.parse_args(argv)
    started = time.perf_counter()
    shots_n, sweep_n, seeds = (6, 3, 1) if args.quick else (args.shots, args.sweep_shots, 5)
    noises = (0.0, 3.0) if args.quick else NOISES_MM
    base = SPIN_EXPERIMENT_BALL
    jobs = {}
    for name, spin in SPINS.items():
        state = np.array([*base["position"], *base["velocity"], *spin])
        for seed in range(seeds):
            jobs[("spin", name, seed)] = (
                state,
                np.array(SPIN_EXPERIMENT_TARGET["target"]),
                SPIN_EXPERIMENT_TARGET["flight_time"],
                3.0,
                True,
                seed,
            )
    states = load_real_shots(shots_n)
    playable = _playable(states)
    print(
        f"{len(playable)} of {len(states)} real shots playable with perfect information", flush=True
    )
    for i in playable:
        jobs[("shot", i, 3.0, True)] = (
            states[i],
            REAL_SHOT_TARGET,
            REAL_SHOT_FLIGHT_TIME,
            3.0,
            True,
            i,
        )
        jobs[("shot", i, 3.0, False)] = (
            states[i],
            REAL_SHOT_TARGET,
            REAL_SHOT_FLIGHT_TIME,
            3.0,
            False,
            i,
        )
    for i in playable[:sweep_n]:
        for noise in noises:
            if noise != 3.0:
                jobs[("shot", i, noise, True)] = (
                    states[i],
                    REAL_SHOT_TARGET,
                    REAL_SHOT_FLIGHT_TIME,
                    noise,
                    True,
                    i,
                )
    keys = list(jobs)
    results = {}
    with ProcessPoolExecutor(max_workers=os.cpu_count() or 2) as pool:
        for k, (key, out) in enumerate(
            zip(keys, pool.map(_play_job, [jobs[k] for k in keys]), strict=True), 1
        ):
            results[key] = out
            if k % 20 == 0 or k == len(keys):
                print(
                    f"    {k}/{len(keys)} plays ({time.perf_counter() - started:.0f} s)", flush=True
                )
    spin = {}
    for name in SPINS:
        errors = [results[("spin", name, s)]["spin_error_at_hit"] for s in range(seeds)]
        errors = [e for e in errors if e is not None]
        spin[name] = {
            "mean": float(np.mean(errors)) if errors else None,
            "max": float(np.max(errors)) if errors else None,
            "n": len(errors),
            "legal": sum(results[("spin", name, s)]["ok"] for s in range(seeds)),
        }
        if errors:
            print(
                f"  spin error at the hit, {name}: mean {spin[name]['mean']:.1%}, max "
                f"{spin[name]['max']:.1%} over {len(errors)} seeds",
                flush=True,
            )
        else:
            print(f"  spin error at the hit, {name}: no seed struck the ball", flush=True)
    replanning = [results[("shot", i, 3.0, True)] for i in playable]
    once = [results[("shot", i, 3.0, False)] for i in playable]
    sweep = {}
    for noise in noises:
        rows = [results[("shot", i, noise, True)] for i in playable[:sweep_n]]
        sweep[f"{noise:g}"] = {"legal_rate": _rate(rows), "n": len(rows)}
    replan_times = (
        np.concatenate([r["replan_times_s"] for r in replanning]) if replanning else np.zeros(1)
    )
    period = 1.0 / 150.0
    print(
        f"  real shots, σ = 3 mm: legal {_rate(replanning):.1%} re-planning, "
        f"{_rate(once):.1%} planning once ({len(playable)} playable shots)",
        flush=True,
    )
    print(
        "  legal rate against noise: "
        + ", ".join(f"{k} mm {v['legal_rate']:.0%}" for k, v in sweep.items()),
        flush=True,
    )
    print(
        f"  planner per re-plan: median {np.median(replan_times) * 1e3:.1f} ms, p90 "
        f"{np.percentile(replan_times, 90) * 1e3:.1f} ms (camera period {period * 1e3:.1f} ms)"
    )
    document = {
        **stamp(),
        "quick": args.quick,
        "compute_s": COMPUTE_S,  # the compute time charged per plan (0: thinking free)
        "camera_default": {"rate_hz": 150.0, "noise_m": 0.003, "latency_s": 0.02, "dropout": 0.02},
        "spin_error_at_hit": spin,
        "real_shots": {
            "sampled": len(states),
            "playable": len(playable),
            "legal_rate_replanning": _rate(replanning),
            "legal_rate_plan_once": _rate(once),
            "landings": [r["landing"] for r in replanning if r["ok"]],
            "failures": sorted({r["message"] for r in replanning if not r["ok"]})[:20],
        },
        "noise_sweep": sweep,
        "planner_time_s": {
            "median": float(np.median(replan_times)),
            "p90": float(np.percentile(replan_times, 90)),
            "camera_period_s": period,
        },
        "spin_histories": {name: results[("spin", name, 0)]["history"] for name in SPINS},
        "spin_truth": {name: results[("spin", name, 0)]["spin_true"] for name in SPINS},
        "wall_time_s": time.perf_counter() - started,
    }
    out = args.out or (RESULTS / ("player_quick.json" if args.quick else "player.json"))
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(document, indent=1) + "\n")
    plot(document, out.with_suffix(".png"))
    print(f"wrote {out} and {out.with_suffix('.png')} ({document['wall_time_s']:.0f} s)")
    return 0


def plot(document: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from drake_tt.output.plots import draw_table_top

    fig, axes = plt.subplots(1, 3, figsize=(15, 4.4), constrained_layout=True)
    ax = axes[0]
    colours = {"topspin": "tab:red", "backspin": "tab:blue", "sidespin": "tab:green"}
    for name, history in document["spin_histories"].items():
        if not history:
            continue
        t = np.array([h[0] for h in history])
        w = np.array([h[1] for h in history])
        s = np.array([h[2] for h in history])
        axis = 2 if name == "sidespin" else 1
        label = "ω_z" if axis == 2 else "ω_y"
        ax.plot(t, w[:, axis], color=colours[name], label=f"{name}: estimated {label}")
        ax.fill_between(
            t, w[:, axis] - s[:, axis], w[:, axis] + s[:, axis], color=colours[name], alpha=0.2
        )
        truth = document["spin_truth"][name]
        if truth is not None:
            ax.axhline(truth[axis], color=colours[name], ls="--", lw=1)
    ax.set(
        xlabel="time (s)",
        ylabel="spin (rad/s)",
        title="spin estimate (±1σ) and the truth at the hit (dashed)",
    )
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    ax = axes[1]
    sweep = document["noise_sweep"]
    x = [float(k) for k in sweep]
    y = [100 * v["legal_rate"] for v in sweep.values()]
    ax.plot(x, y, "o-")
    ax.set(
        xlabel="camera noise σ (mm)",
        ylabel="legal returns (%)",
        ylim=(0, 105),
        title=f"legal returns against noise ({next(iter(sweep.values()))['n']} shots)",
    )
    ax.grid(alpha=0.3)
    ax = axes[2]
    draw_table_top(ax)
    landings = np.array(document["real_shots"]["landings"] or np.zeros((0, 2)))
    if len(landings):
        ax.plot(landings[:, 0], landings[:, 1], ".", color="orange", ms=5)
    ax.plot(*REAL_SHOT_TARGET, "x", color="w", ms=12, mew=3)
    ax.set_aspect("equal")
    ax.set(
        xlim=(-0.1, 1.5),
        ylim=(-0.9, 0.9),
        xlabel="x (m)",
        ylabel="y (m)",
        title="landings with the camera (σ = 3 mm), re-planning",
    )
    fig.savefig(path, dpi=110)
    plt.close(fig)


if __name__ == "__main__":
    raise SystemExit(main())
