"""The one place where results become the documented JSON: each result type
(:class:`BallRun`, :class:`BallPlan` with its re-simulation, :class:`RallyPlan`) has one
function building its document. The schemas in ``docs/schema/`` describe exactly these
documents, and the tests validate every CLI output against them.
"""

from __future__ import annotations

import json
import math
from typing import Any

import numpy as np

from drake_tt.control.rally import RallyPlan
from drake_tt.planning.arm_program import ArmPlan
from drake_tt.planning.ball_types import BallPlan, RacketHit
from drake_tt.planning.verification import BallVerification
from drake_tt.sim.simulator import BallRun

# Every 10th sample of an arm plan (~20 ms apart) keeps the file small.
ARM_SAMPLE_STRIDE = 10


def dumps(document: dict[str, Any]) -> str:
    """Compact JSON; NaN and infinities (not JSON) become null."""
    return json.dumps(finite(document), separators=(",", ":"), allow_nan=False)


def finite(value: Any) -> Any:
    """``value`` with every NaN or infinity replaced by None."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: finite(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [finite(v) for v in value]
    return value


def _list(a) -> list | None:
    return None if a is None else np.asarray(a, dtype=float).tolist()


def ball_run_json(run: BallRun) -> dict[str, Any]:
    """``drake-tt simulate --json``."""
    return {
        "end": run.end,
        "events": [e.as_dict() for e in run.events],
        "trajectory": {
            "time": run.time.tolist(),
            "position": run.position.tolist(),
            "velocity": run.velocity.tolist(),
            "spin": run.spin.tolist(),
        },
    }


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
    document: dict[str, Any] = {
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
    }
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
