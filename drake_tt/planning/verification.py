"""Checks of a ball plan: re-checked against its own constraints with the reference
physics, and re-simulated with the ball ``LeafSystem`` and a racket placed as planned."""

from __future__ import annotations

import enum
import time
from dataclasses import dataclass

import numpy as np

from drake_tt.core import physics
from drake_tt.core.blade import blade_table_depth
from drake_tt.core.geometry import is_over_table
from drake_tt.core.params import Params
from drake_tt.planning.ball_program import BallPlan, RacketHit, face_normal, net_side_heights
from drake_tt.sim.simulator import BallRun, ContactEvent, RacketState, simulate_ball


def check_plan(plan: BallPlan, params: Params, tolerance: float = 1e-6) -> list[str]:
    """Every way the plan's knots break the program's own constraints, one message each,
    naming the phase and knot. Uses the scalar-agnostic reference physics (not the fast
    integrator the planner used), so it also checks the planner's arithmetic."""
    problems: list[str] = []
    if plan.hit is None or plan.knots is None:
        return ["the plan has no trajectory"]
    knots, hit, o = plan.knots, plan.hit, plan.options
    geometry, r = params.geometry, params.ball.radius
    phases = {name: knots.of(name) for name in ("incoming", "approach", "return", "descent")}
    scale = 1.0 + np.abs(knots.state).max(axis=0)

    def close(a, b, what):
        a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
        error = np.max(np.abs(a - b) / (scale if a.shape == scale.shape else 1.0))
        if error > tolerance:
            problems.append(f"{what}: mismatch {error:.3g}")

    for name, (times, states) in phases.items():
        for k in range(len(times) - 1):
            h = times[k + 1] - times[k]
            if h <= 0:
                problems.append(f"{name} knot {k}->{k + 1}: step length {h:.3g} s is not positive")
                continue
            close(
                states[k + 1],
                physics.rk4_step(states[k], h, params),
                f"{name} knot {k}->{k + 1}: dynamics defect",
            )
    _, incoming = phases["incoming"]
    bounce = incoming[-1]
    _, approach = phases["approach"]
    if plan.request.bounced:
        # Planned from past the bounce: the approach starts at the request's state.
        close(approach[0], plan.request.initial_state, "approach knot 0: the request's state")
    else:
        if abs(bounce[2] - r) > tolerance:
            problems.append(
                f"incoming knot {len(incoming) - 1}: table guard z - r = {bounce[2] - r:.3g}"
            )
        if not (is_over_table(bounce[0:3], geometry) and bounce[0] < 0):
            problems.append(f"incoming knot {len(incoming) - 1}: bounce not on the robot's half")
        v, w = physics.table_bounce(bounce[3:6], bounce[6:9], params)
        close(approach[0], np.concatenate([bounce[0:3], v, w]), "approach knot 0: table reset map")
    ball = approach[-1]
    close(
        ball,
        np.concatenate([hit.ball_position, hit.ball_velocity_before, hit.ball_spin_before]),
        "approach last knot: hit state",
    )
    n = face_normal(hit.elevation, hit.azimuth)
    close(n, hit.racket_normal, "hit: racket normal")
    offset = ball[0:3] - hit.racket_position
    if abs(offset @ n - r) > tolerance:
        problems.append(f"hit: racket guard n.(p - p_r) - r = {offset @ n - r:.3g}")
    in_plane = offset - (offset @ n) * n
    if np.linalg.norm(in_plane) > params.racket.radius:
        problems.append("hit: the ball touches outside the blade")
    if n @ (ball[3:6] - hit.racket_velocity) > -o.min_approach_speed + tolerance:
        problems.append("hit: the ball does not approach the face")
    if not o.workspace.contains(hit.racket_position, margin=tolerance):
        problems.append(
            f"hit: racket at {hit.racket_position.round(3).tolist()} outside the workspace"
        )
    if np.linalg.norm(hit.racket_velocity) > o.max_racket_speed + tolerance:
        problems.append("hit: racket faster than the arm can move it")
    blade_problem = blade_in_table(hit, params, tolerance)
    if blade_problem:
        problems.append(f"hit: {blade_problem}")
    _, ret = phases["return"]
    v, w = physics.racket_bounce(ball[3:6], ball[6:9], hit.rotation, hit.racket_velocity, params)
    close(ret[0], np.concatenate([ball[0:3], v, w]), "return knot 0: racket reset map")
    net = ret[-1]
    if abs(net[0]) > tolerance:
        problems.append(f"return last knot: net-plane guard x = {net[0]:.3g}")
    sides = net_side_heights(net, 0.5 * geometry.net_thickness + r, params)[0]
    if np.min(sides) < geometry.net_height + r + o.net_clearance - tolerance:
        problems.append(f"return last knot: passes the net's edge at z = {np.min(sides):.3f} m")
    _, descent = phases["descent"]
    close(descent[0], net, "descent knot 0: continuity at the net plane")
    landing = descent[-1]
    if abs(landing[2] - r) > tolerance:
        problems.append(f"descent last knot: landing guard z - r = {landing[2] - r:.3g}")
    m = o.line_margin - tolerance
    if not (
        m <= landing[0] <= geometry.half_length - m and abs(landing[1]) <= geometry.half_width - m
    ):
        problems.append(
            f"descent last knot: lands at {landing[0:2].round(3).tolist()}, "
            "not on the opponent's half"
        )
    for name, states in (("return", ret[1:-1]), ("descent", descent[1:-1])):
        for k, s in enumerate(states, start=1):
            if s[2] < r - tolerance:
                problems.append(f"{name} knot {k}: below the table's height (z = {s[2]:.3f} m)")
    return problems


@dataclass(frozen=True)
class BallVerification:
    """The plan re-simulated: where and when the return really landed."""

    legal: bool  # crossed the net and landed on the opponent's half
    reason: str
    landing_position: np.ndarray | None
    landing_time_after_hit: float | None
    error_m: float | None  # simulated vs planned landing point
    hit: ContactEvent | None
    run: BallRun
    wall_time_s: float


class ReturnOutcome(str, enum.Enum):
    """What became of a simulated return."""

    LEGAL = "legal"  # crossed the net and landed on the opponent's half
    NO_HIT = "no_hit"  # the racket never touched the ball
    NOT_LANDED = "not_landed"  # the run ended before the return landed
    NET = "net"  # the return hit the net
    MISSED_TABLE = "missed_table"  # its first contact was not the table
    WRONG_HALF = "wrong_half"  # it landed, but not on the opponent's half

    def __str__(self) -> str:
        return self.value


@dataclass(frozen=True)
class ReturnVerdict:
    outcome: ReturnOutcome
    reason: str  # in words, for people

    @property
    def legal(self) -> bool:
        return self.outcome == ReturnOutcome.LEGAL


LEGAL_RETURN = "legal return"


def landing_after_hit(
    run: BallRun, params: Params
) -> tuple[ContactEvent | None, ContactEvent | None, ReturnVerdict]:
    """(racket event, first table event after it, verdict) of a simulated rally."""
    geometry = params.geometry
    hits = run.events_of("racket")
    if not hits:
        reason = f"the racket never touched the ball (the run ended by {run.end})"
        return None, None, ReturnVerdict(ReturnOutcome.NO_HIT, reason)
    hit = hits[0]
    later = [e for e in run.events if e.time > hit.time]
    if not later:
        reason = "the return had not landed when the run ended"
        return hit, None, ReturnVerdict(ReturnOutcome.NOT_LANDED, reason)
    first = later[0]
    if first.kind == "net":
        return hit, None, ReturnVerdict(ReturnOutcome.NET, "the return hit the net")
    if first.kind != "table":
        reason = f"the return missed the table (first contact: {first.kind})"
        return hit, None, ReturnVerdict(ReturnOutcome.MISSED_TABLE, reason)
    if first.position[0] <= 0 or not is_over_table(first.position, geometry):
        reason = (
            f"the return landed at {first.position[0:2].round(3).tolist()}, "
            "not on the opponent's half"
        )
        return hit, first, ReturnVerdict(ReturnOutcome.WRONG_HALF, reason)
    return hit, first, ReturnVerdict(ReturnOutcome.LEGAL, LEGAL_RETURN)


def blade_in_table(hit: RacketHit, params: Params, tolerance: float = 1e-6) -> str:
    """Why the blade at the hit is inside the table top ("" when it is clear), by the
    exact depth of its disc (:func:`drake_tt.core.blade.blade_table_depth`)."""
    depth = blade_table_depth(
        hit.racket_position, hit.racket_normal, params.racket.radius, params.geometry
    )
    if depth <= tolerance:
        return ""
    return f"the blade reaches {depth * 1e3:.1f} mm into the table top"


def free_racket(hit: RacketHit) -> RacketState:
    """A racket moving at the planned velocity that passes through the planned pose at
    the planned hit time (for :class:`ConstantVelocityRacket`, which starts at t = 0)."""
    return RacketState(
        position=hit.racket_position - hit.time * hit.racket_velocity,
        rotation=hit.rotation,
        velocity=hit.racket_velocity,
    )


def verify_ball_plan(plan: BallPlan, params: Params) -> BallVerification:
    """Simulates the request's ball with a racket that moves at the planned velocity
    through the planned pose at the planned hit time. A return is not legal when the
    blade at the hit is inside the table top (the simulator lets the racket pass
    through the table)."""
    started = time.perf_counter()
    hit = plan.hit
    racket = free_racket(hit)
    duration = hit.time + plan.landing_time_after_hit + 0.2
    run = simulate_ball(plan.request.initial_state, params, duration, racket=racket)
    event, landing, verdict = landing_after_hit(run, params)
    legal, reason = verdict.legal, verdict.reason
    blade_problem = blade_in_table(hit, params)
    if blade_problem:
        legal, reason = False, f"{blade_problem} at the hit"
    wall = time.perf_counter() - started
    if landing is None or event is None:
        return BallVerification(False, reason, None, None, None, event, run, wall)
    error = float(np.linalg.norm(landing.position[0:2] - plan.landing_position[0:2]))
    return BallVerification(
        legal, reason, landing.position.copy(), landing.time - event.time, error, event, run, wall
    )
