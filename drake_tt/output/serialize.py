"""The one place where results become the documented JSON: each result type
(:class:`BallRun`, :class:`BallPlan` with its re-simulation, :class:`RallyPlan`,
:class:`PlayResult`, an evaluation's shots) has one function building its document. The
schemas in ``docs/schema/`` describe exactly these documents, and the tests validate every
CLI output against them.

Every document starts with ``schema_version`` (an integer per kind of document, raised
when its layout changes) and ``software`` (the versions of drake_tt, drake, numpy and
numba that made it). :data:`FIELDS` says which field of each result type a document
carries and where; a test holds it against the types and the schemas.
"""

from __future__ import annotations

import functools
import json
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from drake_tt.control.closed_loop import ClosedLoopResult
from drake_tt.control.match import RallyResult, ShotRecord
from drake_tt.control.player import PlayerConfig, PlayResult, Replan
from drake_tt.control.rally import RallyPlan
from drake_tt.core.versions import versions
from drake_tt.perception.camera import CameraConfig
from drake_tt.planning.arm_program import ArmPlan
from drake_tt.planning.ball_types import BallPlan, KnotTrajectory, RacketHit
from drake_tt.planning.robust_types import RobustReport
from drake_tt.planning.target_types import TargetChoice
from drake_tt.planning.verification import BallVerification
from drake_tt.sim.events import ContactEvent
from drake_tt.sim.simulator import BallRun

# Every 10th sample of an arm plan (~20 ms apart) keeps the file small.
ARM_SAMPLE_STRIDE = 10

# The layout version of each kind of document (its schema's ``schema_version``).
SIMULATE_SCHEMA_VERSION = 1  # drake-tt simulate --json
PLAN_SCHEMA_VERSION = 2  # drake-tt plan --json, with or without --no-arm (2: robust)
PLAY_SCHEMA_VERSION = 3  # drake-tt play --json (2: check lane, spin before the bounce; 3: robust)
EVALUATE_SETTINGS_SCHEMA_VERSION = 1  # drake-tt evaluate: OUT/settings.json
EVALUATE_ROW_SCHEMA_VERSION = 1  # drake-tt evaluate: a line of OUT/results.jsonl
EVALUATE_SUMMARY_SCHEMA_VERSION = 2  # drake-tt evaluate: OUT/summary.json
DEMO_SCHEMA_VERSION = 1  # drake-tt demo: OUT/demo.json
RALLY_SCHEMA_VERSION = 1  # drake-tt rally --json (two robots)
RALLY_ROW_SCHEMA_VERSION = 1  # drake-tt evaluate --rallies: a line of OUT/rallies.jsonl
RALLY_SUMMARY_SCHEMA_VERSION = 1  # drake-tt evaluate --rallies: OUT/rally_summary.json
EXAMPLE_SCHEMA_VERSION = 1  # an example script's result file: these two fields first


@functools.lru_cache(maxsize=1)
def _software() -> tuple[tuple[str, str], ...]:
    return tuple(versions().items())


def software_versions() -> dict[str, str]:
    """``{"drake_tt": ..., "drake": ..., "numpy": ..., "numba": ...}`` as installed (read
    once per process); every document records it under ``software``."""
    return dict(_software())


def stamped(schema_version: int, document: dict[str, Any]) -> dict[str, Any]:
    """``document`` after its ``schema_version`` and ``software``."""
    return {"schema_version": schema_version, "software": software_versions(), **document}


def dumps(document: dict[str, Any]) -> str:
    """Compact JSON; NaN and infinities (not JSON) become null."""
    return json.dumps(finite(document), separators=(",", ":"), allow_nan=False)


def finite_json(value: Any, where: str = "", found: list[str] | None = None) -> Any:
    """``value`` as plain JSON values (numpy scalars and arrays too), every NaN or
    infinity replaced by None; ``found`` collects where they were."""
    if isinstance(value, float) and not math.isfinite(value):
        if found is not None:
            found.append(where or "value")
        return None
    if isinstance(value, (np.floating, np.integer)):
        return finite_json(value.item(), where, found)
    if isinstance(value, dict):
        return {k: finite_json(v, f"{where}.{k}" if where else str(k), found)
                for k, v in value.items()}  # fmt: skip
    if isinstance(value, (list, tuple, np.ndarray)):
        return [finite_json(v, f"{where}[{i}]", found) for i, v in enumerate(list(value))]
    return value


def finite(value: Any) -> Any:
    """``value`` with every NaN or infinity replaced by None."""
    return finite_json(value)


def _list(a) -> list | None:
    return None if a is None else np.asarray(a, dtype=float).tolist()


def ball_run_json(run: BallRun) -> dict[str, Any]:
    """``drake-tt simulate --json``."""
    return stamped(SIMULATE_SCHEMA_VERSION, {
        "end": run.end,
        "events": [e.as_dict() for e in run.events],
        "trajectory": {
            "time": run.time.tolist(),
            "position": run.position.tolist(),
            "velocity": run.velocity.tolist(),
            "spin": run.spin.tolist(),
        },
    })  # fmt: skip


def hit_json(hit: RacketHit) -> dict[str, Any]:
    return {
        "time": hit.time,
        "ball_position": _list(hit.ball_position),
        "ball_velocity_before": _list(hit.ball_velocity_before),
        "ball_velocity_after": _list(hit.ball_velocity_after),
        "ball_spin_before": _list(hit.ball_spin_before),
        "ball_spin_after": _list(hit.ball_spin_after),
        "racket_position": _list(hit.racket_position),
        "racket_normal": _list(hit.racket_normal),
        "racket_velocity": _list(hit.racket_velocity),
        "racket_rpy": _list(hit.racket_rpy),
        "racket_elevation_deg": float(np.degrees(hit.elevation)),
        "racket_azimuth_deg": float(np.degrees(hit.azimuth)),
    }


def _planned_landing(plan: BallPlan) -> dict[str, Any]:
    return {
        "target": _list(plan.request.target),
        "target_time_after_hit": plan.request.flight_time,
        "planned_position": _list(plan.landing_position),
        "planned_time_after_hit": plan.landing_time_after_hit,
        "target_error_m": plan.landing_error_m,
        "time_error_s": plan.time_error_s,
    }


def _ball_document(plan: BallPlan, landing: dict[str, Any] | None, times: dict) -> dict:
    """The fields every plan document shares."""
    document: dict[str, Any] = stamped(PLAN_SCHEMA_VERSION, {
        "status": plan.status.value,
        "message": plan.message,
        "solver": plan.options.solver,
        "formulation": plan.options.formulation,
        "cost": plan.options.cost,
        "violated_constraints": list(plan.violated_constraints),
        "solver_status": plan.solver_status,
        "evaluations": plan.evaluations,
        "hit": hit_json(plan.hit) if plan.hit is not None else None,
        "landing": landing,
        "solve_time_s": times,
        "robust": plan.robust.to_dict() if plan.robust is not None else None,
        "target_choice": (
            plan.target_choice.to_dict() if plan.target_choice is not None else None
        ),
    })  # fmt: skip
    if plan.hit is not None:
        document["knots"] = {
            "time": plan.knots.time.tolist(),
            "phase": list(plan.knots.phase),
            "state": plan.knots.state.tolist(),
        }
    return document


def ball_plan_json(plan: BallPlan, verification: BallVerification | None) -> dict[str, Any]:
    """``drake-tt plan --no-arm --json``: the ball plan and its re-simulation with a free
    racket."""
    landing = None
    if plan.hit is not None:
        v = verification
        landing = {
            **_planned_landing(plan),
            "simulated_position": _list(v.landing_position) if v else None,
            "simulated_time_after_hit": v.landing_time_after_hit if v else None,
            "error_m": v.error_m if v else None,
            "legal": bool(v.legal) if v else False,
            "simulation": v.reason if v else None,
        }
    times = {
        "ball": plan.solve_time_s,
        "verify": verification.wall_time_s if verification else None,
    }
    return _ball_document(plan, landing, times)


def arm_json(arm: ArmPlan | None) -> dict[str, Any] | None:
    if arm is None:
        return None
    sampled = arm.time is not None
    return {
        "status": arm.status.value,
        "message": arm.message,
        "joint_names": list(arm.joint_names),
        "within_limits": bool(arm.within_limits),
        "problems": list(arm.problems),
        "peak_joint_speed_fraction": arm.peak_joint_speed_fraction,
        "peak_acceleration_fraction": arm.peak_acceleration_fraction,
        "peak_torque_fraction": arm.peak_torque_fraction,
        "hit_errors": dict(arm.hit_errors),
        "time": arm.time[::ARM_SAMPLE_STRIDE].tolist() if sampled else None,
        "q": arm.q[::ARM_SAMPLE_STRIDE].tolist() if sampled else None,
        "qdot": arm.qdot[::ARM_SAMPLE_STRIDE].tolist() if sampled else None,
    }


def rally_json(rally: RallyPlan) -> dict[str, Any]:
    """``drake-tt plan --json`` (with the arm): the top-level status and message judge the
    whole plan; ``ball_status``/``ball_message`` keep the ball program's own verdict; the
    landing is the closed loop's."""
    plan, loop = rally.ball, rally.closed_loop
    landing = None
    if plan.hit is not None:
        landing = {
            **_planned_landing(plan),
            "simulated_position": None,
            "simulated_time_after_hit": None,
            "error_m": None,
            "legal": False,
            "simulation": rally.message,
        }
        if loop is not None:
            landing.update(
                simulated_position=_list(loop.landing.position) if loop.landing else None,
                simulated_time_after_hit=loop.landing_time_after_hit,
                error_m=loop.landing_error_m,
                legal=bool(loop.legal),
                simulation=f"closed loop: {loop.reason}",
            )
    times = {
        "ball": plan.solve_time_s,
        "arm": rally.arm.solve_time_s if rally.arm else None,
        "closed_loop": rally.timings.get("closed_loop"),
    }
    document = _ball_document(plan, landing, times)
    document["ball_status"], document["ball_message"] = document["status"], document["message"]
    document["status"], document["message"] = rally.status.value, rally.message
    document["arm"] = arm_json(rally.arm)
    document["ok"] = rally.ok
    return document


def replans_json(replans) -> list[dict[str, Any]]:
    """A player's re-plans (:class:`drake_tt.control.player.Replan`)."""
    return [
        {
            "time": r.time,
            "solve_time_s": r.solve_time_s,
            "status": r.status,
            "hit_time": r.hit_time,
            "landing": _list(r.landing),
            "hit_point": _list(r.hit_point),
            "applied_at": r.applied_at,
            "compute_s": r.compute_s,
            "overran": r.overran,
            "critical_s": r.critical_s,
            "check_s": r.check_s,
            "check_ok": r.check_ok,
            "ball_path": r.ball_path,
            "arm_method": r.arm_method,
            "probability_legal": r.probability_legal,
        }
        for r in replans
    ]


def robust_options_json(o) -> dict[str, Any] | None:
    if o is None:
        return None
    return {
        "confidence": o.confidence, "method": o.method.value,
        "request_covariance": o.request_covariance,
    }  # fmt: skip


def reality_json(r) -> dict[str, Any] | None:
    """The simulated racket's and table's errors (:class:`drake_tt.sim.reality.Reality`)."""
    if r is None:
        return None
    return {
        "seed": r.seed,
        "racket_residuals": None if r.racket_residuals is None else len(r.racket_residuals),
        "table_restitution": None if r.table_restitution is None else list(r.table_restitution),
        "source": r.source,
    }


def play_json(result: PlayResult) -> dict[str, Any]:
    """``drake-tt play --json``: the closed-loop outcome, the estimate against the truth
    over time, every re-plan and the stroke played."""
    camera = result.camera
    hit = result.planned_hit
    landing = result.landing
    return stamped(PLAY_SCHEMA_VERSION, {
        "ok": result.ok,
        "message": result.message,
        "camera": {
            "rate_hz": camera.rate_hz,
            "noise_m": camera.noise_m,
            "latency_s": camera.latency_s,
            "dropout": camera.dropout,
            "seed": camera.seed,
        },
        "replan": {
            "rate_hz": result.config.replan_rate_hz,
            "freeze_s": result.config.freeze_s,
            "replanning": result.config.replan,
            "compute_s": result.config.compute_s,
        },
        "dropped_plans": sum(r.dropped for r in result.replans),
        "overruns": sum(r.overran for r in result.replans),
        "target": _list(result.target),
        "true_initial_state": _list(result.true_state),
        "landing": {
            "position": _list(landing.position[0:2]) if landing is not None else None,
            "error_m": result.landing_error_m,
            "legal": result.legal,
        },
        "hit": {
            "time": hit.time if hit is not None else None,
            "racket_position": _list(hit.racket_position) if hit is not None else None,
            "racket_normal": _list(hit.racket_normal) if hit is not None else None,
            "racket_velocity": _list(hit.racket_velocity) if hit is not None else None,
            "contact_time": result.hit.time if result.hit is not None else None,
        },
        "estimate": {
            "spin_true": _list(result.spin_true),
            "spin_at_hit": _list(result.spin_at_hit),
            "spin_error_at_hit": result.spin_error_at_hit,
            "spin_error_at_hit_rad_s": result.spin_error_at_hit_rad_s,
            "spin_true_before_bounce": _list(result.spin_true_before_bounce),
            "spin_before_bounce": _list(result.spin_before_bounce),
            "spin_error_before_bounce": result.spin_error_before_bounce,
            "spin_error_before_bounce_rad_s": result.spin_error_before_bounce_rad_s,
            "position_rmse_m": result.position_rmse_m,
            "history": [
                {
                    "time": t,
                    "position": _list(mean[0:3]),
                    "velocity": _list(mean[3:6]),
                    "spin": _list(mean[6:9]),
                    "std": _list(std),
                }
                for t, mean, std in result.history
            ],
        },
        "detections": [
            {"time": t, "position": _list(seen), "true_position": _list(truth)}
            for t, seen, truth in result.detections
        ],
        "replans": replans_json(result.replans),
        "robust": (
            result.ball_plan.robust.to_dict()
            if result.ball_plan is not None and result.ball_plan.robust is not None
            else None
        ),
        "target_choice": (
            result.target_choice.to_dict() if result.target_choice is not None else None
        ),
        "robust_options": robust_options_json(result.robust_options),
        "reality": reality_json(result.reality),
        "arm": arm_json(result.arm_plan),
        "wall_time_s": result.wall_time_s,
    })  # fmt: skip


# drake-tt rally ----------------------------------------------------------------------


def _event_json(e: ContactEvent | None) -> dict[str, Any] | None:
    return None if e is None else e.as_dict()


def shot_json(shot: ShotRecord) -> dict[str, Any]:
    """One shot of a two-robot rally (:class:`drake_tt.control.match.ShotRecord`)."""
    return {
        "index": shot.index,
        "hitter": shot.robot,
        "hit": _event_json(shot.hit),
        "racket": {
            "position": _list(shot.racket_position),
            "normal": _list(shot.racket_normal),
            "velocity": _list(shot.racket_velocity),
        },
        "target": _list(shot.target),
        "planned_landing": _list(shot.planned_landing),
        "landing": _event_json(shot.landing),
        "legal": shot.legal,
        "landing_error_m": shot.landing_error_m,
        "margins": {
            "edge_m": shot.edge_margin_m,
            "net_clearance_m": shot.net_clearance_m,
            "probability_legal": shot.probability_legal,
        },
        "track_started": shot.track_started,
        "replans": replans_json(shot.replans),
    }


def match_json(result: RallyResult) -> dict[str, Any]:
    """``drake-tt rally --json``: the rally's setting, every shot and how it ended."""
    call, camera = result.call, result.cameras[0]
    names = result.robot_names
    return stamped(RALLY_SCHEMA_VERSION, {
        "scenario": result.scenario,
        "robots": [{"name": n, "end": e} for n, e in zip(names, ("near", "far"), strict=True)],
        "serve": {
            "kind": "serve" if result.serve else "launcher",
            "id": result.serve_id,
            "state": _list(result.serve_state),
        },
        "camera": {
            "rate_hz": camera.rate_hz,
            "noise_m": camera.noise_m,
            "latency_s": camera.latency_s,
            "dropout": camera.dropout,
            "seeds": [c.seed for c in result.cameras],
        },
        "replan": {
            "rate_hz": result.config.replan_rate_hz,
            "freeze_s": result.config.freeze_s,
            "compute_s": result.config.compute_s,
        },
        "strategy": result.strategy.value,
        "robust_options": robust_options_json(result.robust_options),
        "reality": reality_json(result.reality),
        "max_shots": result.max_shots,
        "end": call.end.value,
        "fault": None if call.fault is None else call.fault.value,
        "fault_by": None if call.fault_by is None else names[call.fault_by],
        "fault_time": call.fault_time,
        "reason": call.reason,
        "length": result.length,
        "shots": [shot_json(s) for s in result.shots],
        "events": [e.as_dict() for e in result.ball.events],
        "simulated_s": result.simulated_s,
        "wall_time_s": result.wall_time_s,
        "setup_s": result.setup_s,
        "real_time_factor": result.real_time_factor,
    })  # fmt: skip


def rally_row_json(
    rally_id: int,
    serve_id: int,
    settings_hash: str,
    host: str | None,
    software=None,
    result: RallyResult | None = None,
    error: str | None = None,
) -> dict[str, Any]:
    """A line of ``drake-tt evaluate --rallies``' OUT/rallies.jsonl: one rally (or the
    error that stopped it)."""
    row: dict[str, Any] = stamped(RALLY_ROW_SCHEMA_VERSION, {
        "rally_id": int(rally_id),
        "serve_id": int(serve_id),
        "settings_hash": settings_hash,
        "host": host,
        "status": "error" if result is None else "played",
        "error": error,
    })  # fmt: skip
    if software is not None:
        row["software"] = software
    if result is None:
        row.update(length=None, end=None, fault=None, fault_by=None, reason=error or "",
                   shots=[], simulated_s=None, wall_time_s=None, setup_s=None,
                   real_time_factor=None)  # fmt: skip
        return row
    call, names = result.call, result.robot_names
    row.update({
        "length": result.length,
        "end": call.end.value,
        "fault": None if call.fault is None else call.fault.value,
        "fault_by": None if call.fault_by is None else names[call.fault_by],
        "reason": call.reason,
        "shots": [
            {
                "hitter": s.robot,
                "time": s.hit.time,
                "legal": s.legal,
                "landing": None if s.landing is None else _list(s.landing.position[0:2]),
                "probability_legal": s.probability_legal,
            }
            for s in result.shots
        ],
        "simulated_s": result.simulated_s,
        "wall_time_s": result.wall_time_s,
        "setup_s": result.setup_s,
        "real_time_factor": result.real_time_factor,
    })  # fmt: skip
    return row


def _quantiles(values) -> dict[str, float | None]:
    if not len(values):
        return {"median": None, "mean": None, "p10": None, "p90": None, "min": None,
                "max": None}  # fmt: skip
    a = np.asarray(values, dtype=float)
    return {"median": float(np.median(a)), "mean": float(a.mean()),
            "p10": float(np.percentile(a, 10)), "p90": float(np.percentile(a, 90)),
            "min": float(a.min()), "max": float(a.max())}  # fmt: skip


def rally_summary_json(
    rows: list[dict],
    settings: dict,
    settings_hash: str,
    played: int,
    wall_s: float,
    interrupted: bool,
    bad_lines: int,
    plot: str | None,
    parameters: dict,
    serves: dict | None = None,
) -> dict[str, Any]:
    """``drake-tt evaluate --rallies``' OUT/rally_summary.json: the rally lengths'
    distribution, how the rallies ended, and how fast they were simulated."""
    ok = [r for r in rows if r["status"] == "played"]
    lengths = [r["length"] for r in ok]
    ends: dict[str, int] = {}
    by: dict[str, int] = {}
    for r in ok:
        key = r["fault"] or r["end"]
        ends[key] = ends.get(key, 0) + 1
        if r["fault_by"] is not None:
            by[r["fault_by"]] = by.get(r["fault_by"], 0) + 1
    histogram: dict[str, int] = {}
    for n in sorted(lengths):
        histogram[str(n)] = histogram.get(str(n), 0) + 1
    simulated = sum(r["simulated_s"] for r in ok)
    wall = sum(r["wall_time_s"] - r["setup_s"] for r in ok)  # the runs, without their setup
    return stamped(RALLY_SUMMARY_SCHEMA_VERSION, {
        "rallies": len(rows),
        "played": len(ok),
        "errors": len(rows) - len(ok),
        "played_now": played,
        "length": _quantiles(lengths),
        "histogram": histogram,
        "ends": dict(sorted(ends.items(), key=lambda kv: -kv[1])),
        "fault_by": by,
        "shots": sum(len(r["shots"]) for r in ok),
        "real_time_factor": {
            **_quantiles([r["real_time_factor"] for r in ok]),
            "overall": wall / simulated if simulated > 0 else None,
        },
        "simulated_s": simulated,
        "wall_time_s": wall,
        "setup_s": sum(r["setup_s"] for r in ok),
        "serves": serves,
        "failure_reasons": sorted({r["error"] for r in rows if r["status"] == "error"})[:20],
        "settings": settings,
        "settings_hash": settings_hash,
        "wall_s": wall_s,
        "interrupted": interrupted,
        "bad_lines": bad_lines,
        "plot": plot,
        "parameters": parameters,
    })  # fmt: skip


# drake-tt evaluate -------------------------------------------------------------------


def evaluate_settings_json(settings: dict[str, Any], digest: str) -> dict[str, Any]:
    """``OUT/settings.json``: what the run plays (``settings``) and their hash."""
    return stamped(EVALUATE_SETTINGS_SCHEMA_VERSION, {"settings": settings, "hash": digest})


def _unplayed(ball: BallPlan, incoming_invalid: bool, wall_s: float) -> dict[str, Any]:
    return {
        "status": str(ball.status),
        "ball_status": str(ball.status),
        "reason": ball.message,
        "out_of_reach": bool(ball.out_of_reach),
        "incoming_invalid": incoming_invalid,
        "legal": False,
        "landing": None,
        "target_error_m": None,
        "spin_error_at_hit": None,
        "ball_s": ball.solve_time_s,
        "arm_s": None,
        "volume_retries": 0,
        "wall_s": wall_s,
    }


def shot_played_json(ball: BallPlan, result: PlayResult | None, wall_s: float) -> dict:
    """A shot's outcome in the player loop: ``ball`` is the perfect-information plan that
    classifies the incoming ball; ``result`` is None when it was not played (it misses
    the table, or the arm cannot meet it)."""
    if result is None:
        return _unplayed(ball, ball.hit is None and not ball.out_of_reach, wall_s)
    landing = result.landing
    return {
        "status": "legal" if result.ok else "not_returned",
        "ball_status": str(ball.status),
        "reason": result.message,
        "out_of_reach": False,
        "incoming_invalid": False,
        "legal": result.ok,
        "landing": None if landing is None else landing.position[0:2].tolist(),
        "target_error_m": result.landing_error_m,
        "spin_error_at_hit": result.spin_error_at_hit,
        "ball_s": ball.solve_time_s,
        "arm_s": None,
        "volume_retries": 0,
        "wall_s": wall_s,
    }


def shot_rally_json(rally: RallyPlan, target, wall_s: float) -> dict[str, Any]:
    """A shot's outcome with perfect information (``plan_rally`` and its closed loop)."""
    loop = rally.closed_loop
    landing = None if loop is None or loop.landing is None else loop.landing.position[0:2]
    target = np.asarray(target, dtype=float)
    return {
        "status": rally.status.value,
        "ball_status": str(rally.ball.status),
        "reason": rally.message,
        "out_of_reach": bool(rally.ball.out_of_reach),
        "incoming_invalid": rally.ball.hit is None and not rally.ball.out_of_reach,
        "arm": None if rally.arm is None else str(rally.arm.status),
        "legal": bool(loop is not None and loop.legal),
        "landing": None if landing is None else landing.tolist(),
        "target_error_m": None if landing is None else float(np.linalg.norm(landing - target)),
        "ball_s": rally.ball.solve_time_s,
        "arm_s": None if rally.arm is None else rally.arm.solve_time_s,
        "volume_retries": rally.retries,
        "wall_s": wall_s,
    }


def shot_error_json(reason: str) -> dict[str, Any]:
    """A shot that raised or whose worker died: its outcome is the reason."""
    return {
        "status": "error",
        "reason": reason,
        "legal": False,
        "out_of_reach": False,
        "incoming_invalid": False,
    }


def evaluate_row_json(
    shot_id: int,
    incoming,
    worker: str | None,
    settings_row: dict[str, Any],
    outcome: dict[str, Any],
    software: dict[str, str] | None = None,
) -> dict[str, Any]:
    """A line of ``OUT/results.jsonl``: the shot, who played it, the run's settings
    (``settings_row``) and its outcome; ``software`` is the versions of the process
    that played it (default: this one's)."""
    return {
        "schema_version": EVALUATE_ROW_SCHEMA_VERSION,
        "software": dict(software) if software is not None else software_versions(),
        "shot_id": shot_id,
        "incoming": [float(v) for v in incoming],
        "worker": worker,
        **settings_row,
        **outcome,
    }


def dump_row(row: dict) -> str:
    """One JSON line; a non-finite number is written as null and named in
    ``non_finite`` (never as the invalid bare ``NaN``)."""
    found: list[str] = []
    clean = finite_json(row, found=found)
    if found:
        clean["non_finite"] = found
    return json.dumps(clean, allow_nan=False)


def volume_retries(row: dict) -> int:
    """A line's ball re-plans with a smaller hitting volume (``volume_retries``; lines
    written before it was named so hold it as ``retries``)."""
    value = row.get("volume_retries", row.get("retries", 0))
    return int(value) if isinstance(value, (int, float)) and math.isfinite(value) else 0


def failure_reasons(rows: list[dict]) -> dict[str, int]:
    """How many shots were not returned for each reason (its text before a colon), most
    frequent first; shots that miss the table do not count."""
    out: dict[str, int] = {}
    for r in rows:
        if r["legal"] or r.get("incoming_invalid"):
            continue
        reason = (r.get("reason") or r["status"]).split(":")[0][:60]
        out[reason] = out.get(reason, 0) + 1
    return dict(sorted(out.items(), key=lambda kv: -kv[1]))


def evaluate_summary_json(
    rows: list[dict],
    *,
    data: str,
    cell: str,
    target,
    flight_time_s: float,
    noise_m: float,
    wall_s: float,
    played: int,
    settings_hash: str,
    errors_now: int,
    interrupted: bool,
    skipped_records: dict[str, int],
    bad_result_lines: int,
    plot: str | None,
    parameters: dict[str, Any],
) -> dict[str, Any]:
    """``OUT/summary.json``: the run's numbers, from its result lines (the last line of
    each shot), how this run went, and the physical parameters it played with."""
    landing = [r for r in rows if not r.get("incoming_invalid") and r["status"] != "error"]
    playable = [r for r in landing if not r.get("out_of_reach")]
    legal = [r for r in playable if r["legal"]]
    errors = [r for r in rows if r["status"] == "error"]
    statuses: dict[str, int] = {}
    for r in rows:
        statuses[r["status"]] = statuses.get(r["status"], 0) + 1
    workers: dict[str, int] = {}
    for r in rows:
        if r.get("worker"):
            workers[r["worker"]] = workers.get(r["worker"], 0) + 1

    def rate(part, whole):
        return len(part) / len(whole) if whole else None

    target_errors = [
        r["target_error_m"]
        for r in legal
        if isinstance(r.get("target_error_m"), (int, float)) and math.isfinite(r["target_error_m"])
    ]
    return stamped(EVALUATE_SUMMARY_SCHEMA_VERSION, {
        "data": data,
        "cell": cell,
        "target": [float(v) for v in target],
        "flight_time_s": flight_time_s,
        "noise_m": noise_m,
        "parameters": parameters,
        "shots": len(rows),
        "errors": len(errors),
        "landing_on_robot_half": len(landing),
        "playable": len(playable),
        "legal": len(legal),
        "legal_rate_landing": rate(legal, landing),
        "legal_rate_playable": rate(legal, playable),
        "out_of_reach_rate_landing": rate([r for r in landing if r.get("out_of_reach")], landing),
        "statuses": statuses,
        "volume_retried": sum(volume_retries(r) > 0 for r in rows),
        "target_error_m_median": float(np.median(target_errors)) if target_errors else None,
        "played_now": played,
        "wall_time_s": wall_s,
        "shots_per_second": played / wall_s if played and wall_s > 0 else None,
        "workers": workers,
        "failure_reasons": failure_reasons(rows),
        "settings_hash": settings_hash,
        "errors_now": errors_now,
        "interrupted": interrupted,
        "skipped_records": dict(skipped_records),
        "bad_result_lines": bad_result_lines,
        "plot": plot,
    })  # fmt: skip


# drake-tt demo -----------------------------------------------------------------------


def _elevation_deg(normal: np.ndarray) -> float:
    return float(np.degrees(np.arcsin(np.clip(normal[2], -1.0, 1.0))))


def spin_return_json(scenario: str, spin, target, rally: RallyPlan) -> dict[str, Any]:
    """A row of ``demo.json``: one scenario's stroke, planned and played in closed loop
    (the face's elevation planned and at the contact, the landing's errors)."""
    ball, arm, loop = rally.ball, rally.arm, rally.closed_loop
    row = {
        "scenario": scenario,
        "spin_rad_s": [float(v) for v in spin],
        "status": ball.status.value,
        "arm_status": arm.status.value if arm else None,
        "ok": rally.ok,
        "planned_elevation_deg": float(np.degrees(ball.hit.elevation)) if ball.hit else None,
        "closed_loop_elevation_deg": None,
        "landing_target_error_m": None,
        "landing_plan_error_m": loop.landing_error_m if loop else None,
        "solve_time_s": {"ball": ball.solve_time_s, "arm": arm.solve_time_s if arm else None},
    }
    if loop is not None and loop.racket_at_hit is not None:
        row["closed_loop_elevation_deg"] = _elevation_deg(loop.racket_at_hit.normal)
        if loop.landing is not None:
            row["landing_target_error_m"] = float(
                np.linalg.norm(loop.landing.position[0:2] - np.asarray(target, dtype=float))
            )
    return row


def demo_json(rows: list[dict], figure: str, holds: bool, out: str) -> dict[str, Any]:
    """``OUT/demo.json``: the rows, the figure and whether the result holds."""
    return stamped(DEMO_SCHEMA_VERSION, {"rows": rows, "figure": figure, "holds": bool(holds),
                                         "out": out})  # fmt: skip


# Which field of each result type each document carries ------------------------------


@dataclass(frozen=True)
class FieldMap:
    """Where a document of ``kind`` (its schema ``docs/schema/<kind>.schema.json``)
    carries the fields of ``type``: ``carried`` maps a field to the document's properties
    holding it (dotted paths from the top, ``[]`` for the items of an array); ``omitted``
    names the fields the document leaves out."""

    type: type
    kind: str
    carried: dict[str, tuple[str, ...]]
    omitted: tuple[str, ...] = ()


def _same(prefix: str, *names: str) -> dict[str, tuple[str, ...]]:
    return {name: (f"{prefix}{name}",) for name in names}


_HIT_VECTORS = ("ball_position", "ball_velocity_before", "ball_velocity_after",
                "ball_spin_before", "ball_spin_after", "racket_position", "racket_normal",
                "racket_velocity")  # fmt: skip
_CLOSED_LOOP_LANDING = {
    "legal": ("landing.legal",),
    "reason": ("landing.simulation",),
    "landing": ("landing.simulated_position",),
    "landing_time_after_hit": ("landing.simulated_time_after_hit",),
    "landing_error_m": ("landing.error_m",),
}

FIELDS: tuple[FieldMap, ...] = (
    FieldMap(BallRun, "simulate", {
        "time": ("trajectory.time",),
        "state": ("trajectory.position", "trajectory.velocity", "trajectory.spin"),
        "events": ("events",),
        "end": ("end",),
    }, omitted=("wall_time_s", "steps")),
    FieldMap(ContactEvent, "simulate", _same("events[].", "kind", "time", "position",
             "velocity_before", "velocity_after", "spin_before", "spin_after", "detail"),
             omitted=("racket",)),
    FieldMap(ContactEvent, "rally", _same("events[].", "kind", "time", "position",
             "velocity_before", "velocity_after", "spin_before", "spin_after", "detail",
             "racket")),
    FieldMap(RallyResult, "rally", {
        **_same("", "shots", "max_shots", "reality", "strategy", "robust_options",
                "simulated_s", "wall_time_s", "setup_s", "scenario"),
        "call": ("end", "fault", "fault_by", "fault_time", "reason"),
        "serve_state": ("serve.state",),
        "serve": ("serve.kind",),
        "serve_id": ("serve.id",),
        "ball": ("events",),
        "robot_names": ("robots",),
        "cameras": ("camera", "camera.seeds"),
        "config": ("replan",),
    }, omitted=("arm_time", "arm_q")),
    FieldMap(RallyResult, "rally_row", {
        **_same("", "shots", "simulated_s", "wall_time_s", "setup_s"),
        "call": ("end", "fault", "fault_by", "reason"),
        "serve_id": ("serve_id",),
    }, omitted=("serve_state", "serve", "ball", "arm_time", "arm_q", "robot_names", "cameras",
                "config", "reality", "scenario", "max_shots", "strategy",
                "robust_options")),
    FieldMap(ShotRecord, "rally_row", {
        "robot": ("shots[].hitter",),
        "hit": ("shots[].time",),
        "legal": ("shots[].legal",),
        "landing": ("shots[].landing",),
        "probability_legal": ("shots[].probability_legal",),
    }, omitted=("index", "hitter", "racket_position", "racket_normal", "racket_velocity",
                "target", "planned_landing", "landing_error_m", "edge_margin_m",
                "net_clearance_m", "replans", "track_started")),
    FieldMap(ShotRecord, "rally", {
        **_same("shots[].", "index", "hit", "landing", "legal", "landing_error_m", "target",
                "planned_landing", "track_started", "replans"),
        "hitter": ("shots[].hitter",),
        "robot": ("shots[].hitter",),
        "racket_position": ("shots[].racket.position",),
        "racket_normal": ("shots[].racket.normal",),
        "racket_velocity": ("shots[].racket.velocity",),
        "edge_margin_m": ("shots[].margins.edge_m",),
        "net_clearance_m": ("shots[].margins.net_clearance_m",),
        "probability_legal": ("shots[].margins.probability_legal",),
    }),
    FieldMap(BallPlan, "plan", {
        **_same("", "status", "message", "hit", "knots", "violated_constraints",
                "evaluations", "solver_status"),
        "request": ("landing.target", "landing.target_time_after_hit"),
        "options": ("solver", "formulation", "cost"),
        "landing_position": ("landing.planned_position",),
        "landing_time_after_hit": ("landing.planned_time_after_hit",),
        "landing_error_m": ("landing.target_error_m",),
        "time_error_s": ("landing.time_error_s",),
        "solve_time_s": ("solve_time_s.ball",),
        "robust": ("robust",),
        "target_choice": ("target_choice",),
    }, omitted=("decision", "out_of_reach", "solver_path", "limited", "warm_state",
                "robust_tightening")),
    FieldMap(RobustReport, "plan", _same("robust.", "probability_legal", "probability_net",
             "probability_in_table", "net_clearance_m", "edge_distance_m", "net_std_m",
             "landing_std_m", "mean_offset_m", "z", "confidence", "margins_met", "method",
             "solves", "message")),
    FieldMap(TargetChoice, "plan", _same("target_choice.", "target", "flight_time",
             "probability_legal", "difficulty", "safe", "confidence", "weight", "opponent",
             "candidates", "wall_time_s", "message")),
    FieldMap(RacketHit, "plan", {
        **_same("hit.", "time", *_HIT_VECTORS),
        "elevation": ("hit.racket_elevation_deg", "hit.racket_rpy"),
        "azimuth": ("hit.racket_azimuth_deg", "hit.racket_rpy"),
    }),
    FieldMap(KnotTrajectory, "plan", _same("knots.", "time", "state", "phase")),
    FieldMap(BallVerification, "plan", {
        "legal": ("landing.legal",),
        "reason": ("landing.simulation",),
        "landing_position": ("landing.simulated_position",),
        "landing_time_after_hit": ("landing.simulated_time_after_hit",),
        "error_m": ("landing.error_m",),
        "wall_time_s": ("solve_time_s.verify",),
    }, omitted=("hit", "run")),
    FieldMap(ArmPlan, "plan", {
        **_same("arm.", "status", "message", "joint_names", "time", "q", "qdot",
                "within_limits", "peak_joint_speed_fraction", "peak_acceleration_fraction",
                "peak_torque_fraction", "hit_errors", "problems"),
        "solve_time_s": ("solve_time_s.arm",),
    }, omitted=("hit_time", "trajectory", "qddot", "torque", "solver_status", "q_hit",
                "method")),
    FieldMap(RallyPlan, "plan", {
        "ball": ("ball_status", "ball_message"),
        "arm": ("arm",),
        "closed_loop": ("landing.simulated_position", "landing.error_m"),
        "message": ("message",),
        "timings": ("solve_time_s.closed_loop",),
    }, omitted=("retries",)),
    FieldMap(ClosedLoopResult, "plan", _CLOSED_LOOP_LANDING,
             omitted=("hit", "racket_at_hit", "racket_position_error_m",
                      "racket_velocity_error_m_s", "ball", "arm_time", "arm_q",
                      "arm_torque_peak_fraction", "wall_time_s")),
    FieldMap(PlayResult, "play", {
        **_same("", "ok", "message", "camera", "target", "detections", "replans",
                "wall_time_s"),
        **_same("estimate.", "spin_true", "spin_at_hit", "spin_error_at_hit",
                "spin_error_at_hit_rad_s", "spin_true_before_bounce", "spin_before_bounce",
                "spin_error_before_bounce", "spin_error_before_bounce_rad_s",
                "position_rmse_m", "history"),
        "config": ("replan",),
        "true_state": ("true_initial_state",),
        "hit": ("hit.contact_time",),
        "landing": ("landing.position",),
        "legal": ("landing.legal",),
        "landing_error_m": ("landing.error_m",),
        "planned_hit": ("hit.time", "hit.racket_position", "hit.racket_normal",
                        "hit.racket_velocity"),
        "arm_plan": ("arm",),
        "ball_plan": ("robust",),
        "target_choice": ("target_choice",),
        "robust_options": ("robust_options",),
        "reality": ("reality",),
    }, omitted=("ball", "arm_time", "arm_q")),
    FieldMap(ArmPlan, "play", _same("arm.", "status", "message", "joint_names", "time", "q",
             "qdot", "within_limits", "peak_joint_speed_fraction", "peak_acceleration_fraction",
             "peak_torque_fraction", "hit_errors", "problems"),
             omitted=("hit_time", "trajectory", "qddot", "torque", "solver_status", "q_hit",
                      "method", "solve_time_s")),
    FieldMap(CameraConfig, "play", _same("camera.", "rate_hz", "noise_m", "latency_s",
                                         "dropout", "seed")),
    FieldMap(PlayerConfig, "play", {
        "replan_rate_hz": ("replan.rate_hz",),
        "freeze_s": ("replan.freeze_s",),
        "replan": ("replan.replanning",),
        "compute_s": ("replan.compute_s",),
    }, omitted=("min_detections", "max_position_std_m")),
    FieldMap(Replan, "play", {
        **_same("replans[].", "time", "solve_time_s", "status", "hit_time", "landing",
                "hit_point", "applied_at", "compute_s", "overran", "critical_s", "check_s",
                "check_ok", "ball_path", "arm_method", "probability_legal"),
        "dropped": ("dropped_plans", "replans[].status"),
    }, omitted=("estimate_time", "bounced", "trajectory")),
    FieldMap(RallyPlan, "evaluate_row", {
        "ball": ("ball_status", "out_of_reach", "incoming_invalid", "ball_s"),
        "arm": ("arm", "arm_s"),
        "closed_loop": ("legal", "landing", "target_error_m"),
        "message": ("reason",),
        "retries": ("volume_retries",),
    }, omitted=("timings",)),
    FieldMap(PlayResult, "evaluate_row", {
        "ok": ("status", "legal"),
        "message": ("reason",),
        "landing": ("landing",),
        "landing_error_m": ("target_error_m",),
        "spin_error_at_hit": ("spin_error_at_hit",),
    }, omitted=("camera", "config", "target", "true_state", "hit", "legal", "spin_true",
                "spin_at_hit", "spin_error_at_hit_rad_s", "spin_true_before_bounce",
                "spin_before_bounce", "spin_error_before_bounce",
                "spin_error_before_bounce_rad_s", "position_rmse_m", "history",
                "detections", "replans",
                "planned_hit", "arm_plan", "ball", "arm_time", "arm_q", "wall_time_s",
                "ball_plan", "target_choice", "robust_options", "reality")),
    FieldMap(RallyPlan, "demo", {
        "ball": ("rows[].status", "rows[].planned_elevation_deg", "rows[].solve_time_s.ball"),
        "arm": ("rows[].arm_status", "rows[].solve_time_s.arm"),
        "closed_loop": ("rows[].closed_loop_elevation_deg", "rows[].landing_target_error_m",
                        "rows[].landing_plan_error_m"),
    }, omitted=("message", "timings", "retries")),
)  # fmt: skip
