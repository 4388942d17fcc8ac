"""The report's experiment (§IV-B, Figs. 8–10) as a reusable function: the same
incoming ball with topspin and with backspin, returned to the same target in the same
time, planned, played by the simulated arm, recorded and plotted. Used by
``drake-tt demo`` and ``examples/fig8_10_spin_returns.py``."""

from __future__ import annotations

import json
import os
import time

from drake_tt.control.rally import plan_rally
from drake_tt.core.params import Params
from drake_tt.evaluation.scenarios import BACKSPIN, TOPSPIN
from drake_tt.output.plots import Trace, plot_traces
from drake_tt.output.serialize import demo_json, spin_return_json
from drake_tt.output.visualization import SceneReplay, start_meshcat
from drake_tt.planning.ball_program import PlannerOptions
from drake_tt.robot.cell import RobotCell
from drake_tt.robot.scene import ArmKinematics


def run_spin_experiment(
    out: str,
    params: Params,
    solver: str = "snopt",
    replays: bool = True,
    cell: RobotCell | None = None,
) -> dict:
    """Runs both strokes; writes ``<name>.html`` replays, ``spin_experiment.png`` and
    ``demo.json`` into ``out``; returns the rows and whether the result holds."""
    kinematics = ArmKinematics(cell)
    meshcat = start_meshcat() if replays else None
    rows, traces = [], []
    for scenario, color in ((TOPSPIN, "tab:red"), (BACKSPIN, "tab:blue")):
        started = time.perf_counter()
        print(f"{scenario.name}: planning and simulating ...", flush=True)
        rally = plan_rally(
            scenario.request(),
            params,
            options=PlannerOptions.for_cell(kinematics.cell, solver=solver),
            kinematics=kinematics,
        )
        print(
            f"{scenario.name}: done in {time.perf_counter() - started:.2f} s ({rally.message})",
            flush=True,
        )
        loop = rally.closed_loop
        row = spin_return_json(scenario.name, scenario.spin, scenario.target, rally)
        if loop is not None and loop.racket_at_hit is not None:
            if meshcat is not None:
                replay = SceneReplay(meshcat, params, cell=kinematics.cell)
                replay.record(loop.ball, arm_positions=loop.arm_positions)
                html = os.path.join(out, f"{scenario.name}.html")
                with open(html, "w") as f:
                    f.write(replay.html())
                row["replay"] = html
            traces.append(
                Trace(
                    f"{scenario.name} (ω_y = {scenario.spin[1]:+.0f} rad/s)",
                    loop.ball.position,
                    color,
                    loop.racket_at_hit.position,
                    loop.racket_at_hit.normal,
                    params.racket.radius,
                )
            )
        rows.append(row)
    figure = os.path.join(out, "spin_experiment.png")
    if traces:
        plot_traces(
            traces,
            figure,
            "Topspin met with a closed face, backspin with an open one",
            target=TOPSPIN.target,
        )
    top, back = rows
    holds = (
        top["closed_loop_elevation_deg"] is not None
        and back["closed_loop_elevation_deg"] is not None
        and top["closed_loop_elevation_deg"] < 0 < back["closed_loop_elevation_deg"]
    )
    result = demo_json(rows, figure, holds, out)
    with open(os.path.join(out, "demo.json"), "w") as f:
        json.dump(result, f, indent=2)
    return result


def print_spin_table(result: dict) -> None:
    def fmt(value, unit, scale=1.0, spec="+.1f"):
        return "-" if value is None else f"{value * scale:{spec}}{unit}"

    print()
    print(
        f"{'spin':<10} {'status':<9} {'face (plan)':>12} {'face (sim)':>11} "
        f"{'to target':>10} {'to plan':>9} {'ball':>8} {'arm':>8}"
    )
    for r in result["rows"]:
        print(
            f"{r['scenario']:<10} {('ok' if r['ok'] else r['status']):<9} "
            f"{fmt(r['planned_elevation_deg'], '°'):>12} "
            f"{fmt(r['closed_loop_elevation_deg'], '°'):>11} "
            f"{fmt(r['landing_target_error_m'], ' mm', 1e3, '.1f'):>10} "
            f"{fmt(r['landing_plan_error_m'], ' mm', 1e3, '.1f'):>9} "
            f"{fmt(r['solve_time_s']['ball'], ' ms', 1e3, '.0f'):>8} "
            f"{fmt(r['solve_time_s']['arm'], ' ms', 1e3, '.0f'):>8}"
        )
    files = [os.path.basename(r["replay"]) for r in result["rows"] if "replay" in r]
    files += ["spin_experiment.png", "demo.json"]
    print(
        f"\nface: racket elevation at the hit (> 0 open); wrote {result['out']}/ "
        f"({', '.join(files)})"
    )
    print(
        "result: backspin is met with an open face and topspin with a closed one"
        if result["holds"]
        else "result: the open/closed face result did NOT hold"
    )
