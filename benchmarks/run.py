"""drake_tt's benchmarks, one entry point: ``python -m benchmarks.run [--quick]``.

1. Solve speed on a fixed, seeded set of scenarios: ball program, arm program and the
   full plan (ball + arm), with SNOPT and IPOPT, cold and warm-started (warm = re-solved
   after an estimation update of a few mm and a few cm/s of the incoming ball).
2. The report's method as baseline: its ball program in CasADi + IPOPT with exact
   Hessians (benchmarks/report_casadi.py); the ratio baseline / ours per scenario.
3. Scaling: ball-program solve time and peak memory against the number of knots.
4. Real shots: a seeded sample of rally shots from the DeepMind data set (D'Ambrosio et
   al., "Achieving Human Level Competitive Robot Table Tennis", ICRA 2025, CC-BY 4.0),
   each planned to one target and run in closed loop, in a process pool.

Prints tables and writes ``benchmarks/results/latest.json`` (``--out`` to change).
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
import os
import resource
import statistics
import subprocess
import sys
import time
import tracemalloc
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from benchmarks.common import RESULTS, SCHEMA_VERSION, stamp
from drake_tt import Params
from drake_tt.evaluation.real_shots import load_shots
from drake_tt.planning.ball_program import BallRequest, PlannerOptions, out_of_reach, plan_ball
from drake_tt.planning.verification import verify_ball_plan
from drake_tt.sim.incoming import InfeasibleRequest, predict_incoming

# A realistic estimation update between two plans: a few mm and a few cm/s.
UPDATE = np.array([0.003, -0.002, 0.004, 0.03, -0.02, 0.02, 0.0, 0.0, 0.0])
# A re-plan comes a camera frame or two after the first plan: the arm already moves.
REPLAN_DELAY_S = 0.02
REAL_SHOT_TARGET = np.array([0.9, 0.0])
REAL_SHOT_FLIGHT_TIME = 0.45


def seeded_scenarios(count: int, seed: int = 7) -> list[BallRequest]:
    """Random rally balls (speeds, spins incl. sidespin) and targets across the
    opponent's half; only those that bounce on our half within the arm's reach."""
    params = Params()
    rng = np.random.default_rng(seed)
    out = []
    while len(out) < count:
        state = np.array(
            [
                rng.uniform(1.0, 1.4),
                rng.uniform(-0.3, 0.3),
                rng.uniform(0.25, 0.35),
                rng.uniform(-6.0, -3.8),
                rng.uniform(-0.5, 0.5),
                rng.uniform(1.2, 2.2),
                rng.uniform(-50, 50),
                rng.uniform(-200, 200),
                rng.uniform(-120, 120),
            ]
        )
        target = np.array([rng.uniform(0.5, 1.1), rng.uniform(-0.5, 0.5)])
        request = BallRequest(state, target, float(rng.uniform(0.4, 0.55)))
        try:
            incoming = predict_incoming(state, params)
        except InfeasibleRequest:
            continue
        if not out_of_reach(incoming, params, PlannerOptions()):
            out.append(request)
    return out


def _summary(values) -> dict:
    values = [v for v in values if v is not None and np.isfinite(v)]
    if not values:
        return {"median": None, "p90": None, "max": None, "n": 0}
    return {
        "median": statistics.median(values),
        "p90": float(np.percentile(values, 90)),
        "max": max(values),
        "n": len(values),
    }


def speed(requests, params, cell: str = "kr6", solvers=("snopt", "ipopt")) -> dict:
    from drake_tt.planning.arm_program import ArmStart, plan_arm
    from drake_tt.robot.cell import load_cell
    from drake_tt.robot.scene import ArmKinematics

    kinematics = ArmKinematics(load_cell(cell))
    # The process's first plan loads the compiled kernels from their disk cache (~0.1 s,
    # timed on its own as first_plan_s): one plan of another ball before the clock runs.
    from drake_tt.evaluation.scenarios import TOPSPIN

    warm_up = plan_ball(TOPSPIN.request(), params, options=PlannerOptions.for_cell(kinematics.cell))
    plan_arm(warm_up.hit, kinematics)
    out = {}
    for solver in solvers:
        options = PlannerOptions.for_cell(kinematics.cell, solver=solver)
        ball_cold, ball_warm, arm_times, arm_warm, plan_cold, plan_warm, solved, errors = (
            [] for _ in range(8)
        )
        arm_solved = arm_warm_solved = 0
        arm_calls = []
        for request in requests:
            plan = plan_ball(request, params, options=options)
            ball_cold.append(plan.solve_time_s)
            solved.append(plan.status == "solved")
            updated = BallRequest(
                request.initial_state + UPDATE, request.target, request.flight_time
            )
            warm = plan_ball(updated, params, options=options, warm_start=plan)
            ball_warm.append(warm.solve_time_s)
            if plan.hit is not None:
                v = verify_ball_plan(plan, params)
                errors.append(v.error_m)
                called = time.perf_counter()
                arm = plan_arm(plan.hit, kinematics)
                arm_calls.append(time.perf_counter() - called)  # with the check and samples
                arm_solved += arm.status == "solved"
                arm_times.append(arm.solve_time_s)
                plan_cold.append(plan.solve_time_s + arm.solve_time_s)
                if warm.hit is not None and arm.trajectory is not None:
                    # Re-planned from the moving arm, with the previous stroke as guess.
                    traj, t0 = arm.trajectory, REPLAN_DELAY_S
                    state = [f.value(t0)[:, 0] for f in
                             (traj, traj.MakeDerivative(1), traj.MakeDerivative(2))]  # fmt: skip
                    again = plan_arm(warm.hit, kinematics, start=ArmStart(t0, *state), previous=arm)
                    arm_warm_solved += again.status == "solved"
                    arm_warm.append(again.solve_time_s)
                    plan_warm.append(warm.solve_time_s + again.solve_time_s)
        out[solver] = {
            "solved": int(sum(solved)),
            "n": len(requests),
            "ball_cold_s": _summary(ball_cold),
            "ball_warm_s": _summary(ball_warm),
            "arm_s": _summary(arm_times),
            "arm_warm_s": _summary(arm_warm),
            "arm_call_s": _summary(arm_calls),
            "arm_solved": arm_solved,
            "arm_warm_solved": arm_warm_solved,
            "plan_cold_s": _summary(plan_cold),
            "plan_warm_s": _summary(plan_warm),
            "max_resimulated_landing_error_m": max(e for e in errors if e is not None),
            "ball_cold_each_s": ball_cold,
        }
        r = out[solver]
        print(
            f"  {cell}, {solver}: solved {r['solved']}/{r['n']}; ball cold "
            f"{_ms(r['ball_cold_s'])}, warm {_ms(r['ball_warm_s'])}; arm {_ms(r['arm_s'])}, "
            "re-planned "
            f"{_ms(r['arm_warm_s'])}; full plan cold "
            f"{_ms(r['plan_cold_s'])}, warm {_ms(r['plan_warm_s'])}",
            flush=True,
        )
    return out


def _ms(s: dict) -> str:
    if s["median"] is None:
        return "-"
    return f"median {s['median'] * 1e3:.1f} ms (p90 {s['p90'] * 1e3:.1f})"


def baseline(requests, params, ours_each) -> dict:
    from benchmarks.report_casadi import solve_report_baseline

    times, builds, ratios, iterations, legal, target_errors, time_errors = ([] for _ in range(7))
    geometry = params.geometry
    for i, request in enumerate(requests):
        result = solve_report_baseline(request, params)
        times.append(result.solve_time_s)
        builds.append(result.build_time_s)
        iterations.append(result.iterations)
        ratios.append(result.solve_time_s / ours_each[i])
        lands = (
            0 < result.landing[0] <= geometry.half_length
            and abs(result.landing[1]) <= geometry.half_width
        )
        legal.append(bool(result.success and lands))
        target_errors.append(float(np.linalg.norm(result.landing[0:2] - request.target)))
        time_errors.append(abs(result.flight_time - request.flight_time))
        print(
            f"    scenario {i + 1}/{len(requests)}: {result.status}, "
            f"{result.solve_time_s:.2f} s (+{result.build_time_s:.2f} s to build), "
            f"{result.solve_time_s / ours_each[i]:.0f}x ours",
            flush=True,
        )
    return {
        "formulation": "report §III-B: 3 x 50 knots, 12-dim states, one h per knot, RK4, "
        "CasADi SX + IPOPT exact Hessian",
        "median_s": statistics.median(times),
        "p90_s": float(np.percentile(times, 90)),
        "median_build_s": statistics.median(builds),
        "ratio_median": statistics.median(ratios),
        "ratio_each": ratios,
        "median_iterations": statistics.median(iterations),
        "lands_on_opponent_half": sum(legal),
        "n": len(requests),
        "target_error_m": _summary(target_errors),
        "time_error_s": _summary(time_errors),
    }


def _scaling_job(args):
    kind, size, requests = args
    params = Params()
    if kind == "shooting":
        options = PlannerOptions(hit_steps=size[0], net_steps=size[1], landing_steps=size[2])
        knots = sum(size) + 3
    else:
        options = PlannerOptions(formulation="report", report_knots=size)
        knots = 4 * (size + 1)
    plan_ball(requests[0], params, options=PlannerOptions())  # load the solvers' libraries first
    before_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    times = [plan_ball(r, params, options=options).solve_time_s for r in requests]
    peak_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    tracemalloc.start()
    plan_ball(requests[0], params, options=options)
    python_peak_mb = tracemalloc.get_traced_memory()[1] / 2**20
    tracemalloc.stop()
    return {
        "formulation": kind,
        "knots": knots,
        "median_s": statistics.median(times),
        "peak_rss_mb": peak_mb,  # the whole fresh process, Drake and solvers loaded
        "rss_growth_mb": peak_mb - before_mb,  # growth of that peak while solving
        "python_peak_mb": python_peak_mb,  # Python allocations during one solve
    }


def scaling(requests, quick: bool) -> list[dict]:
    jobs = [("shooting", s, requests) for s in [(2, 2, 2), (3, 4, 4), (6, 8, 8), (12, 16, 16)]]
    jobs += [("report", n, requests) for n in ([6, 12] if quick else [6, 12, 24])]
    rows = []
    # One fresh process per size, so that peak memory belongs to that size alone.
    context = multiprocessing.get_context("spawn")
    for job in jobs:
        with ProcessPoolExecutor(max_workers=1, mp_context=context) as pool:
            row = pool.submit(_scaling_job, job).result()
            rows.append(row)
            print(
                f"  {row['formulation']:8s} {row['knots']:4d} knots: median "
                f"{row['median_s'] * 1e3:8.1f} ms, process peak {row['peak_rss_mb']:.0f} MB "
                f"(+{row['rss_growth_mb']:.1f} MB while solving), Python peak "
                f"{row['python_peak_mb']:.1f} MB",
                flush=True,
            )
    return rows


def load_real_shots(count: int, seed: int = 2025) -> list[np.ndarray]:
    """A seeded sample of rally states towards the robot, in drake_tt's frame."""
    return [shot.state for shot in load_shots("rallies", count, seed)]


_WORKER_KINEMATICS: dict = {}


def _real_shot_job(job):
    """One real shot through drake-tt evaluate's own per-shot function."""
    from drake_tt.evaluation.evaluate import shot_outcome
    from drake_tt.robot.cell import load_cell
    from drake_tt.robot.scene import ArmKinematics

    state, cell_name = job
    if cell_name not in _WORKER_KINEMATICS:  # parse the models once per worker and cell
        _WORKER_KINEMATICS[cell_name] = ArmKinematics(load_cell(cell_name))
    out = shot_outcome(
        _WORKER_KINEMATICS[cell_name], Params(), state, REAL_SHOT_TARGET, REAL_SHOT_FLIGHT_TIME
    )
    return {
        **out,
        "rally": out["status"],
        "status": out["ball_status"],
        "message": out["reason"],
    }


REAL_SHOT_CELLS = ("kr6", "kr6_rail")
REAL_SHOT_KEYS = (
    "n",
    "landing_on_robot_half",
    "out_of_reach_rate_landing",
    "legal_rate_landing",
    "legal_rate_playable",
    "arm_failure_rate",
    "within_20cm_rate",
)


def real_shots(count: int, cell: str = "kr6") -> dict:
    """The closed-loop outcome of a seeded sample of real rally shots, for one cell.

    Rates: the incoming balls that land on the robot's half are the ones a player could
    return ("landing"); of those, "playable" are the ones the ball program does not find
    out of the cell's reach. Arm failures count the solved ball plans whose stroke the arm
    program could not make (unreachable or outside the limits)."""
    from drake_tt.output.serialize import volume_retries

    states = load_real_shots(count)
    results = []
    started = time.perf_counter()
    with ProcessPoolExecutor(max_workers=os.cpu_count() or 2) as pool:
        jobs = [(state, cell) for state in states]
        for i, r in enumerate(pool.map(_real_shot_job, jobs, chunksize=2), start=1):
            results.append(r)
            if i % 20 == 0 or i == len(states):
                print(
                    f"    {cell}: {i}/{len(states)} shots ({time.perf_counter() - started:.0f} s)",
                    flush=True,
                )
    n = len(results)
    landing = [r for r in results if not r["incoming_invalid"]]
    playable = [r for r in landing if not r["out_of_reach"]]
    legal = [r for r in playable if r["legal"]]
    ball_solved = [r for r in results if r["status"] == "solved"]
    arm_failed = [r for r in ball_solved if r["arm"] != "solved"]
    errors = [r["target_error_m"] for r in legal]
    within = [e for e in errors if e <= 0.20]

    def rate(part, whole):
        return len(part) / len(whole) if whole else None

    return {
        "cell": cell,
        "source": "D'Ambrosio et al., ICRA 2025, google-deepmind/competitive_robot_table_tennis "
        "(CC-BY 4.0), deepmind_rallies.json",
        "target": REAL_SHOT_TARGET.tolist(),
        "flight_time_s": REAL_SHOT_FLIGHT_TIME,
        "n": n,
        "landing_on_robot_half": len(landing),
        "incoming_not_plannable": n - len(landing),
        "solved": rate(ball_solved, results),
        "out_of_reach_rate_landing": rate([r for r in landing if r["out_of_reach"]], landing),
        "legal_rate_landing": rate(legal, landing),
        "legal_rate_playable": rate(legal, playable),
        "arm_failure_rate": rate(arm_failed, ball_solved),
        "retried": sum(volume_retries(r) > 0 for r in results),
        "statuses": {
            s: sum(r["rally"] == s for r in results) for s in sorted({r["rally"] for r in results})
        },
        "within_20cm_rate": rate(within, legal),
        "target_error_m": _summary(errors),
        "ball_time_s": _summary([r["ball_s"] for r in results]),
        "arm_time_s": _summary([r["arm_s"] for r in results]),
        "landings": [r["landing"] for r in legal],
        "wall_time_s": time.perf_counter() - started,
        "failures": sorted({r["message"] for r in playable if not r["legal"]})[:20],
    }


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument(
        "--quick",
        action="store_true",
        help="2 scenarios, 6 real shots, fewer sizes (minutes, not more)",
    )
    parser.add_argument(
        "--out",
        type=Path,
        default=None,
        help="result file (default benchmarks/results/latest.json)",
    )
    parser.add_argument(
        "--startup",
        action="store_true",
        help="only the fresh-process figures (first ball plan, whole `drake-tt plan` "
        "process), written into the result file's `startup` entry (seconds)",
    )
    parser.add_argument("--scenarios", type=int, default=None)
    parser.add_argument("--shots", type=int, default=None)
    args = parser.parse_args(argv)
    if args.startup:
        return _startup_only(args.out or (RESULTS / "latest.json"), 3 if args.quick else 7)
    params = Params()
    n_scenarios = args.scenarios or (2 if args.quick else 20)
    n_shots = args.shots or (6 if args.quick else 200)
    started = time.perf_counter()
    requests = seeded_scenarios(n_scenarios)
    print(f"1. solve speed, {len(requests)} seeded scenarios", flush=True)
    # SNOPT for both cells first: run right after the IPOPT pass, the rail's ball plans
    # once took 13.3 ms (median) against 8.5-9.0 ms in a process of their own.
    speeds = speed(requests, params, solvers=("snopt",))
    speeds["snopt_kr6_rail"] = speed(requests, params, cell="kr6_rail", solvers=("snopt",))["snopt"]
    speeds["ipopt"] = speed(requests, params, solvers=("ipopt",))["ipopt"]
    print("2. the report's ball program, CasADi + IPOPT (exact Hessian)", flush=True)
    base = baseline(requests, params, speeds["snopt"]["ball_cold_each_s"])
    print(
        f"  median {base['median_s']:.2f} s; ours / theirs: baseline is "
        f"{base['ratio_median']:.0f}x slower (median)",
        flush=True,
    )
    print("3. scaling with the number of knots", flush=True)
    scale = scaling(requests[:2], args.quick)
    print(
        f"4. real shots: {n_shots} rally shots, target {REAL_SHOT_TARGET.tolist()}, "
        f"{REAL_SHOT_FLIGHT_TIME} s (data: D'Ambrosio et al., ICRA 2025, CC-BY 4.0)",
        flush=True,
    )
    shots = {}
    for cell in REAL_SHOT_CELLS:
        shots[cell] = s = real_shots(n_shots, cell)
        print(
            f"  {cell}: of {s['landing_on_robot_half']} shots landing on the robot's half "
            f"{_pct(s['out_of_reach_rate_landing'])} out of reach, legal returns "
            f"{_pct(s['legal_rate_landing'])} ({_pct(s['legal_rate_playable'])} of the "
            f"playable); arm failures after a solved ball plan {_pct(s['arm_failure_rate'])}",
            flush=True,
        )
    print("5. the first plan in a fresh process (imports and compiled-kernel cache included)")
    first = first_plan(3 if not args.quick else 1)
    print(f"  median {first['median']:.2f} s over {first['n']} fresh processes", flush=True)
    snopt = speeds["snopt"]
    startup_result = startup(3 if args.quick else 7)
    result = {
        **stamp(),
        "quick": args.quick,
        "plan_time_s": {
            "median_cold": snopt["plan_cold_s"]["median"],
            "median_warm": snopt["plan_warm_s"]["median"],
            "p90_cold": snopt["plan_cold_s"]["p90"],
        },
        "ball_time_s": {
            "median_cold": snopt["ball_cold_s"]["median"],
            "median_warm": snopt["ball_warm_s"]["median"],
        },
        "arm_time_s": {
            "median_cold": snopt["arm_s"]["median"],
            "median_warm": snopt["arm_warm_s"]["median"],
        },
        "rail_time_s": {  # the kr6_rail cell (one more joint), SNOPT
            "plan_median_cold": speeds["snopt_kr6_rail"]["plan_cold_s"]["median"],
            "plan_median_warm": speeds["snopt_kr6_rail"]["plan_warm_s"]["median"],
            "arm_median_cold": speeds["snopt_kr6_rail"]["arm_s"]["median"],
            "arm_median_warm": speeds["snopt_kr6_rail"]["arm_warm_s"]["median"],
        },
        "baseline": {"median_s": base["median_s"], "ratio_median": base["ratio_median"]},
        "first_plan_s": first["median"],
        "startup": startup_result,
        "real_shots": {
            cell: {k: v for k, v in s.items() if k in REAL_SHOT_KEYS} for cell, s in shots.items()
        },
        "details": {
            "speed": speeds,
            "baseline": base,
            "scaling": scale,
            "real_shots": shots,
            "first_plan": first,
        },
        "wall_time_s": time.perf_counter() - started,
    }
    out = args.out or (RESULTS / ("latest_quick.json" if args.quick else "latest.json"))
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(result, indent=2) + "\n")
    print(f"wrote {out} ({result['wall_time_s']:.0f} s)")
    return 0


_FIRST_PLAN = """
import time
started = time.perf_counter()
from drake_tt.core.params import Params
from drake_tt.evaluation.scenarios import TOPSPIN
from drake_tt.planning.ball_program import plan_ball
from drake_tt.planning.arm_program import plan_arm
plan = plan_ball(TOPSPIN.request(), Params())
assert plan.status == "solved", plan.message
arm = plan_arm(plan.hit)
assert arm.status == "solved", arm.message
print(time.perf_counter() - started)
"""


def first_plan(repeats: int) -> dict:
    """Seconds from a fresh interpreter's first import to its first full plan, ball and
    arm (the interpreter's own start-up excluded), median of ``repeats`` processes."""
    times = []
    for _ in range(repeats):
        done = subprocess.run(
            [sys.executable, "-c", _FIRST_PLAN], capture_output=True, text=True, check=True
        )
        times.append(float(done.stdout.strip().splitlines()[-1]))
    return {"median": float(np.median(times)), "each": times, "n": repeats}


# The README's example: a ball plan with its check, no arm.
PLAN_COMMAND = (
    "plan --position 1.2,0.1,0.3 --velocity -4.5,0,1.5 --spin 0,-60,0 --target 0.9,-0.3 "
    "--time 0.45 --no-arm"
)
# Targets (fresh process, kernels compiled): the first ball plan, and the whole command.
FIRST_BALL_PLAN_TARGET_S = 0.100
PLAN_PROCESS_TARGET_S = 0.8

_FIRST_BALL_PLAN = """
import sys, time
started = time.perf_counter()
import numpy as np
from drake_tt.core.params import Params
from drake_tt.planning.ball_program import BallRequest, plan_ball
imported = time.perf_counter()
request = BallRequest(np.array([1.2, 0.1, 0.3, -4.5, 0, 1.5, 0, -60, 0.0]), np.array([0.9, -0.3]),
                      0.45)
plan = plan_ball(request, Params())
done = time.perf_counter()
assert plan.status == "solved", plan.message
print(imported - started, done - imported, "numba" in sys.modules)
"""


def first_ball_plan(repeats: int) -> dict:
    """The first ``plan_ball`` in a fresh interpreter (its imports timed apart): seconds,
    median of ``repeats`` processes, and whether numba was loaded for it."""
    imports, plans, numba = [], [], []
    for _ in range(repeats):
        done = subprocess.run(
            [sys.executable, "-c", _FIRST_BALL_PLAN], capture_output=True, text=True, check=True
        )
        a, b, c = done.stdout.split()[-3:]
        imports.append(float(a))
        plans.append(float(b))
        numba.append(c == "True")
    return {
        "median_s": statistics.median(plans),
        "each_s": plans,
        "imports_median_s": statistics.median(imports),
        "numba_loaded": any(numba),
        "target_s": FIRST_BALL_PLAN_TARGET_S,
        "met": statistics.median(plans) <= FIRST_BALL_PLAN_TARGET_S,
        "n": repeats,
    }


def plan_process(repeats: int) -> dict:
    """Wall and CPU seconds of the whole ``drake-tt plan ... --no-arm`` process (the
    README's example), median of ``repeats`` runs after one not counted."""
    command = [sys.executable, "-m", "drake_tt", *PLAN_COMMAND.split()]
    walls, cpus = [], []
    for i in range(repeats + 1):
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        started = time.perf_counter()
        subprocess.run(command, capture_output=True, check=True)
        wall = time.perf_counter() - started
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
        if i:
            walls.append(wall)
            cpus.append(after.ru_utime - before.ru_utime + after.ru_stime - before.ru_stime)
    return {
        "command": f"drake-tt {PLAN_COMMAND}",
        "median_wall_s": statistics.median(walls),
        "each_wall_s": walls,
        "median_cpu_s": statistics.median(cpus),
        "target_s": PLAN_PROCESS_TARGET_S,
        "met": statistics.median(walls) <= PLAN_PROCESS_TARGET_S,
        "n": repeats,
    }


def startup(repeats: int) -> dict:
    from drake_tt.planning import compile_kernels

    kernels = {name: compile_kernels.status(name) for name in compile_kernels.MODULES}
    first = first_ball_plan(repeats)
    print(
        f"  first ball plan in a fresh process: median {first['median_s'] * 1e3:.0f} ms "
        f"(target {FIRST_BALL_PLAN_TARGET_S * 1e3:.0f} ms; imports before it "
        f"{first['imports_median_s']:.2f} s; numba loaded: {first['numba_loaded']})",
        flush=True,
    )
    process = plan_process(repeats)
    print(
        f"  whole `drake-tt plan --no-arm` process: median {process['median_wall_s']:.2f} s "
        f"wall, {process['median_cpu_s']:.2f} s CPU (target {PLAN_PROCESS_TARGET_S} s)",
        flush=True,
    )
    return {"kernels": kernels, "first_ball_plan": first, "plan_process": process}


def _startup_only(out: Path, repeats: int) -> int:
    print("fresh-process figures (kernels as built)", flush=True)
    result = json.loads(out.read_text()) if out.exists() else {}
    result["schema_version"] = SCHEMA_VERSION  # the file's layout; the rest keeps its stamp
    result["startup"] = {**stamp(), **startup(repeats)}
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(result, indent=2) + "\n")
    print(f"wrote {out}")
    return 0


def _pct(x):
    return "-" if x is None else f"{x:.0%}"


if __name__ == "__main__":
    sys.exit(main())
