"""The free-time hybrid ball trajectory optimisation (report §III-B, docs/design.md §4).

Given the incoming ball's state, a target point on the opponent's half and a flight time
after the hit, find where, when and how the racket must meet the ball: its face centre,
face normal and velocity at the impact.

Mode sequence: flight → table (our half) → flight → racket → flight → net plane → flight
→ table (opponent's half). Two formulations share the physics, constraints and costs:

``shooting`` (default)
    The incoming flight is uncontrolled, so it is predicted once (:mod:`incoming`) and
    not optimised over; the program's decision variables are the hit time after the
    bounce, the racket's face angles and velocity, and the times to the net plane and to
    the landing. The phases after the bounce are RK4 rollouts with one step length per
    phase; their derivatives come from analytic sensitivities (:mod:`flight`), the racket
    map's from AutoDiffXd through :func:`physics.racket_bounce`.
``report``
    The report's formulation: every knot of every phase is a decision variable, with
    RK4 defect constraints (one step length per phase, docs/design.md §4), reset-map and
    guard constraints at the phase boundaries. See :mod:`drake_tt.report_program`.

Costs (named, weighted in :class:`CostWeights`): 10 ‖p_land,xy − goal‖² and
10 (t_flight − t_goal)² as in the report; regularisation of the racket *velocity* and of
the face's deviation from a flat stroke (the report's ‖x_r‖², which also pulls the hit
towards the world origin, is available as ``cost="report"`` for comparison).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np
from pydrake.autodiffutils import AutoDiffXd, ExtractGradient, ExtractValue, InitializeAutoDiff
from pydrake.math import RollPitchYaw, RollPitchYaw_, RotationMatrix, RotationMatrix_
from pydrake.math import cos as _cos
from pydrake.math import sin as _sin
from pydrake.solvers import IpoptSolver, MathematicalProgram, SnoptSolver, SolverOptions
from threadpoolctl import threadpool_limits

from drake_tt import flight, physics
from drake_tt.incoming import IncomingBall, InfeasibleRequest, predict_incoming
from drake_tt.params import Params
from drake_tt.scene import HITTING_VOLUME, HittingVolume

SOLVED, NEAREST_FEASIBLE, FAILED = "solved", "nearest_feasible", "failed"


# -- racket face parametrisation ----------------------------------------------------------


def face_normal(elevation, azimuth) -> np.ndarray:
    """Unit face normal from its elevation (up, rad; > 0 = open face) and azimuth (about
    +z from +x, rad): n = (cos e cos a, cos e sin a, sin e). Scalar-agnostic."""
    ce = _cos(elevation)
    return np.array([ce * _cos(azimuth), ce * _sin(azimuth), _sin(elevation)])


def racket_rotation(elevation, azimuth) -> np.ndarray:
    """R_WR with z = :func:`face_normal`, x horizontal; scalar-agnostic, singularity-free.

    The bounce maps ignore the roll about the normal (the blade is round); this roll
    (x_R horizontal) is the one reported as ``racket_rpy``.
    """
    n = face_normal(elevation, azimuth)
    x = np.array([-_sin(azimuth), _cos(azimuth), 0.0 * azimuth])
    y = np.array([n[1] * x[2] - n[2] * x[1], n[2] * x[0] - n[0] * x[2], n[0] * x[1] - n[1] * x[0]])
    return np.column_stack([x, y, n])


# -- requests, options, results -----------------------------------------------------------


@dataclass(frozen=True)
class BallRequest:
    """What to plan: the incoming ball and where/when its return should land."""

    initial_state: np.ndarray  # [p, v, ω] in W (m, m/s, rad/s)
    target: np.ndarray  # (x, y) on the opponent's half, m
    flight_time: float  # s from the hit to the landing

    def __post_init__(self) -> None:
        state = np.asarray(self.initial_state, dtype=float)
        target = np.asarray(self.target, dtype=float)
        if state.shape != (9,) or not np.all(np.isfinite(state)):
            raise ValueError("initial_state must be 9 finite numbers [p, v, w]")
        if target.shape != (2,) or not np.all(np.isfinite(target)):
            raise ValueError("target must be 2 finite numbers (x, y)")
        if not (math.isfinite(self.flight_time) and 0.0 < self.flight_time <= 5.0):
            raise ValueError(f"flight_time must be in (0, 5] s, got {self.flight_time}")
        object.__setattr__(self, "initial_state", state)
        object.__setattr__(self, "target", target)


@dataclass(frozen=True)
class CostWeights:
    """Every cost term's weight, in one place (units make each term dimensionless).

    The regularisation weights trade a little goal accuracy for conditioning: at 1e-3
    the optimum sits ~2 ms and ~1 mm off an attainable goal; at 1e-5 it is exact but
    SNOPT needs ~1.5x and IPOPT ~20x more evaluations (measured on the spin scenarios).
    """

    landing_position: float = 10.0  # 1/m^2, report
    flight_time: float = 10.0  # 1/s^2, report
    racket_velocity: float = 1e-3  # s^2/m^2
    face_angles: float = 1e-3  # 1/rad^2, deviation from a flat face (normal +x)
    step_lengths: float = 1e-3  # 1/s^2, the report's ||h||^2 (1.0 in the report)
    racket_state: float = 1.0  # the report's ||x_r||^2, only with cost="report"


@dataclass(frozen=True)
class PlannerOptions:
    """Formulation, solver and the bounds a legal, playable return must respect."""

    solver: str = "snopt"  # "snopt" | "ipopt"
    formulation: str = "shooting"  # "shooting" | "report"
    cost: str = "velocity"  # "velocity" | "report" (the report's literal ||x_r||^2)
    weights: CostWeights = field(default_factory=CostWeights)
    # RK4 steps per phase (shooting): bounce -> hit, hit -> net plane, net -> landing.
    # 3/4/4 keeps the re-simulated landing within 0.1 mm of the plan (benchmarks/ball.py).
    hit_steps: int = 3
    net_steps: int = 4
    landing_steps: int = 4
    # Knots per phase (report formulation).
    report_knots: int = 12
    workspace: HittingVolume = HITTING_VOLUME
    max_racket_speed: float = 6.0  # m/s, the arm's reach (peak joint speeds x lever arms)
    max_face_angle: float = math.radians(70.0)  # |elevation|, |azimuth| bounds, rad
    min_approach_speed: float = 0.5  # m/s the ball must close on the face at the hit
    net_clearance: float = 0.005  # m above net height + ball radius
    line_margin: float = 0.02  # m inside the opponent's lines
    goal_tolerance: float = 0.02  # m: within this the plan counts as "solved"
    time_tolerance: float = 0.01  # s
    constraint_tolerance: float = 1e-6
    max_iterations: int = 500

    def __post_init__(self) -> None:
        if self.solver not in ("snopt", "ipopt"):
            raise ValueError(f"solver must be 'snopt' or 'ipopt', got {self.solver!r}")
        if self.formulation not in ("shooting", "report"):
            raise ValueError(
                f"formulation must be 'shooting' or 'report', got {self.formulation!r}"
            )
        if self.cost not in ("velocity", "report"):
            raise ValueError(f"cost must be 'velocity' or 'report', got {self.cost!r}")


@dataclass(frozen=True)
class RacketHit:
    """The racket and ball at the impact, in W."""

    time: float  # s from the request's start
    ball_position: np.ndarray
    ball_velocity_before: np.ndarray
    ball_spin_before: np.ndarray
    ball_velocity_after: np.ndarray
    ball_spin_after: np.ndarray
    racket_position: np.ndarray  # centre of the face, where the ball touches it
    racket_normal: np.ndarray
    racket_velocity: np.ndarray
    elevation: float  # rad, > 0 open face
    azimuth: float  # rad

    @property
    def rotation(self) -> np.ndarray:
        return racket_rotation(self.elevation, self.azimuth)

    @property
    def racket_rpy(self) -> np.ndarray:
        return RollPitchYaw(RotationMatrix(self.rotation)).vector()


@dataclass(frozen=True)
class KnotTrajectory:
    """The planned hybrid trajectory: knots with times and the phase each belongs to.

    Phases: "incoming" (start → table bounce), "approach" (bounce → hit), "return"
    (hit → net plane), "descent" (net plane → landing). Consecutive knots of a phase are
    one RK4 step apart; the first knot of "approach" / "return" is the reset of the last
    knot before it.
    """

    time: np.ndarray  # (K,)
    state: np.ndarray  # (K, 9)
    phase: list[str]

    def of(self, phase: str) -> tuple[np.ndarray, np.ndarray]:
        index = [i for i, p in enumerate(self.phase) if p == phase]
        return self.time[index], self.state[index]


@dataclass
class BallPlan:
    """The result of :func:`plan_ball`. ``status``: "solved" (goal met within the
    tolerances), "nearest_feasible" (a legal return, but off the goal by
    ``landing_error_m`` / ``time_error_s``) or "failed" (``message`` says why and
    ``violated_constraints`` names what the solver could not satisfy)."""

    status: str
    message: str
    request: BallRequest
    options: PlannerOptions
    hit: RacketHit | None = None
    knots: KnotTrajectory | None = None
    landing_position: np.ndarray | None = None
    landing_time_after_hit: float | None = None
    landing_error_m: float | None = None
    time_error_s: float | None = None
    violated_constraints: list[str] = field(default_factory=list)
    solve_time_s: float = 0.0
    evaluations: int = 0
    solver_status: str = ""
    decision: np.ndarray | None = None  # the solution, for warm starts
    out_of_reach: bool = False  # the ball never comes within the arm's hitting volume


# -- the shooting formulation -------------------------------------------------------------

# Decision vector layout (shooting).
TAU, ELEVATION, AZIMUTH, VR0, T_NET, T_FLIGHT = 0, 1, 2, 3, 6, 7
DECISION_SIZE = 8


@dataclass
class _Rollout:
    """Values and Jacobians (w.r.t. the decision vector) of one evaluation."""

    hit_states: np.ndarray
    hit: np.ndarray
    J_hit: np.ndarray
    after: np.ndarray
    J_after: np.ndarray
    return_states: np.ndarray
    J_return: list[np.ndarray]
    descent_states: np.ndarray
    J_descent: list[np.ndarray]


def _phase(x0, J0, step, d_step_dz, steps, params):
    """Rolls a phase out and carries the Jacobians to every knot."""
    states, Phis, d_steps = flight.rollout_knots(x0, step, steps, params)
    J = [Phi @ J0 + np.outer(d, d_step_dz) for Phi, d in zip(Phis, d_steps, strict=True)]
    return states, J


class ShootingProgram:
    """The condensed program (see module docstring), as a Drake MathematicalProgram."""

    def __init__(
        self, request: BallRequest, params: Params, options: PlannerOptions, incoming: IncomingBall
    ):
        self.request, self.params, self.options, self.incoming = request, params, options, incoming
        self._cache: dict[bytes, _Rollout] = {}
        self.evaluations = 0
        self.prog = MathematicalProgram()
        self.z = self.prog.NewContinuousVariables(DECISION_SIZE, "z")
        self._bounds()
        self._constraints()
        self._costs()

    # -- evaluation ---------------------------------------------------------------------

    def rollout(self, z: np.ndarray) -> _Rollout:
        key = np.asarray(z, dtype=float).tobytes()
        cached = self._cache.get(key)
        if cached is not None:
            return cached
        self.evaluations += 1
        o, params = self.options, self.params
        z = np.asarray(z, dtype=float)
        e = np.eye(DECISION_SIZE)
        # Bounce -> hit: hit_steps RK4 steps of tau / hit_steps.
        x_b = self.incoming.state_after_bounce
        hit_states, J_hit_list = _phase(
            x_b,
            np.zeros((9, DECISION_SIZE)),
            z[TAU] / o.hit_steps,
            e[TAU] / o.hit_steps,
            o.hit_steps,
            params,
        )
        hit, J_hit = hit_states[-1], J_hit_list[-1]
        # Racket reset: AutoDiff through the shared physics, w.r.t. (v, w, angles, v_r).
        ad = InitializeAutoDiff(np.concatenate([hit[3:9], z[ELEVATION:T_NET]]))[:, 0]
        R = racket_rotation(ad[6], ad[7])
        v_after, w_after = physics.racket_bounce(ad[0:3], ad[3:6], R, ad[8:11], params)
        reset = np.concatenate([v_after, w_after])
        G = ExtractGradient(reset)
        after = np.concatenate([hit[0:3], ExtractValue(reset)[:, 0]])
        J_after = np.zeros((9, DECISION_SIZE))
        J_after[0:3] = J_hit[0:3]
        J_after[3:9] = G[:, 0:6] @ J_hit[3:9]
        J_after[3:9, ELEVATION:T_NET] += G[:, 6:11]
        # Hit -> net plane, net plane -> landing.
        return_states, J_return = _phase(
            after, J_after, z[T_NET] / o.net_steps, e[T_NET] / o.net_steps, o.net_steps, params
        )
        descent = (z[T_FLIGHT] - z[T_NET]) / o.landing_steps
        descent_states, J_descent = _phase(
            return_states[-1],
            J_return[-1],
            descent,
            (e[T_FLIGHT] - e[T_NET]) / o.landing_steps,
            o.landing_steps,
            params,
        )
        result = _Rollout(
            hit_states,
            hit,
            J_hit,
            after,
            J_after,
            return_states,
            J_return,
            descent_states,
            J_descent,
        )
        if len(self._cache) > 64:
            self._cache.clear()
        self._cache[key] = result
        return result

    # -- program ------------------------------------------------------------------------

    def _bounds(self) -> None:
        o = self.options
        after_t = self.incoming.after_time - self.incoming.bounce_time
        tau_max = max(float(after_t[-1]), 0.05)
        lower = np.array(
            [
                0.01,
                -o.max_face_angle,
                -o.max_face_angle,
                -o.max_racket_speed,
                -o.max_racket_speed,
                -o.max_racket_speed,
                0.02,
                0.05,
            ]
        )
        upper = np.array(
            [
                tau_max,
                o.max_face_angle,
                o.max_face_angle,
                o.max_racket_speed,
                o.max_racket_speed,
                o.max_racket_speed,
                2.0,
                3.0,
            ]
        )
        self.lower, self.upper = lower, upper
        self.prog.AddBoundingBoxConstraint(lower, upper, self.z).evaluator().set_description(
            "decision_bounds"
        )
        # The ball spends at least 20 ms between the net plane and the landing.
        self.prog.AddLinearConstraint(
            np.array([[0, 0, 0, 0, 0, 0, -1.0, 1.0]]), [0.02], [np.inf], self.z
        ).evaluator().set_description("landing_after_net")

    def _add(self, name: str, fn, lower, upper) -> None:
        """Registers a named constraint fn(z) -> (value, jacobian) evaluated on the cache."""
        lower, upper = np.atleast_1d(lower).astype(float), np.atleast_1d(upper).astype(float)
        self.named_constraints.append((name, fn, lower, upper))

    def _add_to_program(self) -> None:
        """All named constraints as one Drake constraint: one Python call per solver
        evaluation instead of one per name (the names stay in :meth:`violations`)."""
        lower = np.concatenate([c[2] for c in self.named_constraints])
        upper = np.concatenate([c[3] for c in self.named_constraints])

        def values_and_jacobian(z):
            parts = [c[1](z) for c in self.named_constraints]
            return np.concatenate([v for v, _ in parts]), np.vstack([j for _, j in parts])

        def evaluate(z):
            if z.dtype == object:
                value, jac = values_and_jacobian(ExtractValue(z)[:, 0])
                return InitializeAutoDiff(value, jac @ ExtractGradient(z))[:, 0]
            return values_and_jacobian(z)[0]

        self.prog.AddConstraint(
            evaluate,
            lower,
            upper,
            self.z,
            description="+".join(c[0] for c in self.named_constraints),
        )

    def _constraints(self) -> None:
        o, params = self.options, self.params
        geometry, r = params.geometry, params.ball.radius
        self.named_constraints = []

        def net_plane(z):
            roll = self.rollout(z)
            return roll.return_states[-1][[0]], roll.J_return[-1][[0]]

        reach = 0.5 * geometry.net_thickness + r

        def net_clearance(z):
            # Heights at x = -+(t/2 + r), where the ball could touch the net's top edge,
            # from the state at the net plane (quadratic in x: a near-parabola over 2 cm).
            roll = self.rollout(z)
            heights, dheights = net_side_heights(roll.return_states[-1], reach, params)
            return heights, dheights @ roll.J_return[-1]

        def landing_height(z):
            roll = self.rollout(z)
            return roll.descent_states[-1][[2]], roll.J_descent[-1][[2]]

        def landing_area(z):
            roll = self.rollout(z)
            return roll.descent_states[-1][0:2], roll.J_descent[-1][0:2]

        def return_above_table(z):
            roll = self.rollout(z)
            heights = [s[2] for s in roll.return_states[1:-1]] + [
                s[2] for s in roll.descent_states[1:-1]
            ]
            jac = [J[2] for J in roll.J_return[1:-1]] + [J[2] for J in roll.J_descent[1:-1]]
            return np.array(heights), np.array(jac)

        def approach(z):
            roll = self.rollout(z)
            n, J_n = _normal_and_jacobian(z)
            closing = roll.hit[3:6] - z[VR0:T_NET]
            J_closing = roll.J_hit[3:6].copy()
            J_closing[:, VR0:T_NET] -= np.eye(3)
            return np.array([n @ closing]), (closing @ J_n + n @ J_closing)[None, :]

        def workspace(z):
            roll = self.rollout(z)
            n, J_n = _normal_and_jacobian(z)
            return roll.hit[0:3] - r * n, roll.J_hit[0:3] - r * J_n

        def racket_speed(z):
            v_r = z[VR0:T_NET]
            jac = np.zeros((1, DECISION_SIZE))
            jac[0, VR0:T_NET] = 2.0 * v_r
            return np.array([v_r @ v_r]), jac

        m = o.line_margin
        steps_above = o.net_steps - 1 + o.landing_steps - 1
        self._add("net_plane", net_plane, 0.0, 0.0)
        self._add(
            "net_clearance",
            net_clearance,
            np.full(2, geometry.net_height + r + o.net_clearance),
            np.full(2, np.inf),
        )
        self._add("landing_on_table", landing_height, r, r)
        self._add(
            "landing_in_opponent_half",
            landing_area,
            [m, -geometry.half_width + m],
            [geometry.half_length - m, geometry.half_width - m],
        )
        self._add(
            "return_above_table",
            return_above_table,
            np.full(steps_above, r),
            np.full(steps_above, np.inf),
        )
        self._add("ball_approaches_face", approach, -np.inf, -o.min_approach_speed)
        w = o.workspace
        self._add("hit_in_workspace", workspace, [w.x[0], w.y[0], w.z[0]], [w.x[1], w.y[1], w.z[1]])
        self._add("racket_speed", racket_speed, -np.inf, o.max_racket_speed**2)
        self._add_to_program()

    def _costs(self) -> None:
        def cost(z):
            if z.dtype == object:
                value, grad = self.cost_and_gradient(ExtractValue(z)[:, 0])
                return AutoDiffXd(value, grad @ ExtractGradient(z))
            return self.cost_and_gradient(z)[0]

        self.prog.AddCost(cost, self.z, description="cost")

    def cost_terms(self, z: np.ndarray) -> dict[str, tuple[float, np.ndarray]]:
        """Every cost term's value and gradient, by name (weights applied)."""
        o, w = self.options, self.options.weights
        roll = self.rollout(z)
        land, J_land = roll.descent_states[-1], roll.J_descent[-1]
        goal = land[0:2] - self.request.target
        terms: dict[str, tuple[float, np.ndarray]] = {}
        terms["landing_position"] = (
            w.landing_position * goal @ goal,
            2 * w.landing_position * goal @ J_land[0:2],
        )
        dt = z[T_FLIGHT] - self.request.flight_time
        g = np.zeros(DECISION_SIZE)
        g[T_FLIGHT] = 2 * w.flight_time * dt
        terms["flight_time"] = (w.flight_time * dt * dt, g)
        steps = np.array(
            [
                z[TAU] / o.hit_steps,
                z[T_NET] / o.net_steps,
                (z[T_FLIGHT] - z[T_NET]) / o.landing_steps,
            ]
        )
        counts = np.array([o.hit_steps, o.net_steps, o.landing_steps])
        d_steps = np.zeros((3, DECISION_SIZE))
        d_steps[0, TAU] = 1 / o.hit_steps
        d_steps[1, T_NET] = 1 / o.net_steps
        d_steps[2, T_FLIGHT], d_steps[2, T_NET] = 1 / o.landing_steps, -1 / o.landing_steps
        weight_h = w.racket_state if o.cost == "report" else w.step_lengths
        terms["step_lengths"] = (
            weight_h * np.sum(counts * steps**2),
            2 * weight_h * (counts * steps) @ d_steps,
        )
        v_r = z[VR0:T_NET]
        g = np.zeros(DECISION_SIZE)
        if o.cost == "report":
            # The report's x_r^T x_r: racket position, Euler angles and velocity.
            n, J_n = _normal_and_jacobian(z)
            p_r = roll.hit[0:3] - self.params.ball.radius * n
            J_p = roll.J_hit[0:3] - self.params.ball.radius * J_n
            rpy, J_rpy = _rpy_and_jacobian(z)
            value = p_r @ p_r + rpy @ rpy + v_r @ v_r
            g = 2 * p_r @ J_p + 2 * rpy @ J_rpy
            g[VR0:T_NET] += 2 * v_r
            terms["racket_state"] = (w.racket_state * value, w.racket_state * g)
        else:
            g[VR0:T_NET] = 2 * w.racket_velocity * v_r
            terms["racket_velocity"] = (w.racket_velocity * v_r @ v_r, g)
            angles = z[ELEVATION:VR0]
            g = np.zeros(DECISION_SIZE)
            g[ELEVATION:VR0] = 2 * w.face_angles * angles
            terms["face_angles"] = (w.face_angles * angles @ angles, g)
        return terms

    def cost_and_gradient(self, z: np.ndarray) -> tuple[float, np.ndarray]:
        terms = self.cost_terms(z)
        return sum(v for v, _ in terms.values()), sum(g for _, g in terms.values())

    def violations(self, z: np.ndarray) -> list[str]:
        """Named constraints violated at z, with the amount (for honest failure reports)."""
        out = []
        tol = self.options.constraint_tolerance
        for name, fn, lower, upper in self.named_constraints:
            value = fn(z)[0]
            excess = np.maximum(lower - value, 0.0) + np.maximum(value - upper, 0.0)
            if np.max(excess) > tol * max(1.0, np.max(np.abs(value))):
                out.append(f"{name} (violated by {np.max(excess):.3g})")
        if np.any(z < self.lower - tol) or np.any(z > self.upper + tol):
            out.append("decision_bounds")
        if z[T_FLIGHT] - z[T_NET] < 0.02 - tol:
            out.append("landing_after_net")
        return out

    # -- initial guess -------------------------------------------------------------------

    def initial_guess(self) -> np.ndarray:
        """Hit where the post-bounce ball is deepest inside the workspace; return with
        a drag-free ballistic arc and the mirror-law racket (spin ignored)."""
        o, params = self.options, self.params
        inc = self.incoming
        w = o.workspace
        centre = w.center
        positions = inc.after_state[:, 0:3]
        inside = np.array([w.contains(p) for p in positions])
        score = np.linalg.norm(
            (positions - centre) / np.array([np.ptp(w.x), np.ptp(w.y), np.ptp(w.z)]), axis=1
        )
        score[~inside] += 10.0
        i = max(int(np.argmin(score)), 1)
        tau = float(inc.after_time[i] - inc.bounce_time)
        ball = inc.after_state[i]
        p_h, v_in = ball[0:3], ball[3:6]
        T = float(np.clip(self.request.flight_time, 0.15, 2.0))
        goal = np.array(
            [*np.clip(self.request.target, [0.3, -0.6], [1.2, 0.6]), params.ball.radius]
        )
        g = np.array([0.0, 0.0, -params.gravity])
        v_out = (goal - p_h) / T - 0.5 * g * T
        n = v_out - v_in
        n /= np.linalg.norm(n)
        elevation = float(np.clip(math.asin(np.clip(n[2], -1, 1)), -1.0, 1.0))
        azimuth = float(np.clip(math.atan2(n[1], n[0]), -1.0, 1.0))
        n = face_normal(elevation, azimuth)
        e = params.racket.restitution
        speed = (v_out @ n + e * (v_in @ n)) / (1 + e)
        v_r = np.clip(speed * n, -0.9 * o.max_racket_speed, 0.9 * o.max_racket_speed)
        t_net = float(np.clip(-p_h[0] / max(v_out[0], 0.5), 0.05, T - 0.05))
        z = np.array([tau, elevation, azimuth, *v_r, t_net, T])
        return np.clip(z, self.lower, self.upper)


def net_side_heights_of(state, reach: float, params: Params) -> np.ndarray:
    """Heights of the ball centre at x = -reach and x = +reach, extrapolated from its
    state at the net plane (x = 0) along its path: z(x) = z0 + z' x + z'' x^2 / 2 with
    z' = v_z/v_x and z'' = (a_z v_x − v_z a_x)/v_x^3 (a near-parabola over 2 cm).
    Scalar-agnostic."""
    a = physics.flight_acceleration(state[3:6], state[6:9], params)
    vx, vz = state[3], state[5]
    slope = vz / vx
    curvature = (a[2] * vx - vz * a[0]) / (vx * vx * vx)
    return np.array(
        [state[2] + sign * reach * slope + 0.5 * reach**2 * curvature for sign in (-1.0, 1.0)]
    )


def net_side_heights(state: np.ndarray, reach: float, params: Params):
    """:func:`net_side_heights_of` for a float state, with d/dstate (2, 9)."""
    ad = InitializeAutoDiff(np.asarray(state, dtype=float))[:, 0]
    heights = net_side_heights_of(ad, reach, params)
    return ExtractValue(heights)[:, 0], ExtractGradient(heights)


def _normal_and_jacobian(z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    e, a = z[ELEVATION], z[AZIMUTH]
    n = face_normal(e, a)
    J = np.zeros((3, DECISION_SIZE))
    J[:, ELEVATION] = [-math.sin(e) * math.cos(a), -math.sin(e) * math.sin(a), math.cos(e)]
    J[:, AZIMUTH] = [-math.cos(e) * math.sin(a), math.cos(e) * math.cos(a), 0.0]
    return n, J


def _rpy_and_jacobian(z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    ad = InitializeAutoDiff(z[ELEVATION:VR0])[:, 0]
    R = RotationMatrix_[AutoDiffXd](np.asarray(racket_rotation(ad[0], ad[1])))
    rpy = RollPitchYaw_[AutoDiffXd](R).vector()
    J = np.zeros((3, DECISION_SIZE))
    J[:, ELEVATION:VR0] = ExtractGradient(rpy)
    return ExtractValue(rpy)[:, 0], J


# -- solving -------------------------------------------------------------------------------


def _solver(options: PlannerOptions):
    solver = SnoptSolver() if options.solver == "snopt" else IpoptSolver()
    settings = SolverOptions()
    if options.solver == "snopt":
        settings.SetOption(solver.id(), "Major iterations limit", options.max_iterations)
        settings.SetOption(solver.id(), "Major optimality tolerance", 1e-5)
        settings.SetOption(solver.id(), "Major feasibility tolerance", 1e-8)
    else:
        settings.SetOption(solver.id(), "max_iter", options.max_iterations)
        settings.SetOption(solver.id(), "tol", 1e-6)
        settings.SetOption(solver.id(), "constr_viol_tol", 1e-8)
        settings.SetOption(solver.id(), "acceptable_tol", 1e-4)
        settings.SetOption(solver.id(), "acceptable_constr_viol_tol", 1e-7)
        settings.SetOption(solver.id(), "acceptable_iter", 5)
        settings.SetOption(solver.id(), "mu_strategy", "adaptive")
        # Drake's IPOPT has no exact Hessian; a longer L-BFGS memory converges in ~30
        # evaluations where the default (6) stalls for thousands (measured).
        settings.SetOption(solver.id(), "limited_memory_max_history", 20)
        settings.SetOption(solver.id(), "print_level", 0)
    return solver, settings


def _solver_status(options: PlannerOptions, result) -> str:
    details = result.get_solver_details()
    if options.solver == "snopt":
        return f"SNOPT info {details.info}"
    return f"IPOPT {details.ConvertStatusToString()}"


def out_of_reach(incoming: IncomingBall, params: Params, options: PlannerOptions) -> str:
    """Why the arm cannot meet this ball at all ("" when it can): the ball's path after
    the bounce never passes within a ball radius of the hitting volume."""
    w = options.workspace
    margin = params.ball.radius
    if any(w.contains(p, margin=margin) for p in incoming.after_state[:, 0:3]):
        return ""
    lowest = incoming.after_state[:, 0:3]
    closest = lowest[np.argmin([np.linalg.norm(p - w.center) for p in lowest])]
    return (
        "out of reach: after its bounce the ball never passes through the hitting volume "
        f"(x {w.x}, y {w.y}, z {w.z} m); nearest at {closest.round(3).tolist()}"
    )


def plan_ball(
    request: BallRequest,
    params: Params,
    options: PlannerOptions | None = None,
    warm_start: BallPlan | None = None,
) -> BallPlan:
    """Plans the racket's hit for ``request``; never raises for an impossible request —
    the plan's status and message say what happened.

    The solve runs with numpy's BLAS on one thread: its matrices are small, and on a
    2-core machine BLAS threads competing with the solver made the report formulation
    6-8x slower (measured)."""
    with threadpool_limits(limits=1, user_api="blas"):
        return _plan_ball(request, params, options, warm_start)


def _plan_ball(
    request: BallRequest,
    params: Params,
    options: PlannerOptions | None,
    warm_start: BallPlan | None,
) -> BallPlan:
    options = options or PlannerOptions()
    started = time.perf_counter()
    try:
        incoming = predict_incoming(request.initial_state, params)
    except InfeasibleRequest as err:
        return BallPlan(
            status=FAILED,
            message=str(err),
            request=request,
            options=options,
            solve_time_s=time.perf_counter() - started,
        )
    if options.formulation == "report":
        from drake_tt.report_program import solve_report_program

        return solve_report_program(request, params, options, incoming, warm_start, started)
    unreachable = out_of_reach(incoming, params, options)
    if unreachable:
        return BallPlan(
            status=FAILED,
            message=unreachable,
            request=request,
            options=options,
            out_of_reach=True,
            solve_time_s=time.perf_counter() - started,
        )
    program = ShootingProgram(request, params, options, incoming)
    solver, settings = _solver(options)
    guesses = []
    if (
        warm_start is not None
        and warm_start.decision is not None
        and len(warm_start.decision) == DECISION_SIZE
    ):
        guesses.append(np.clip(warm_start.decision, program.lower, program.upper))
    guesses.append(program.initial_guess())
    best = None
    for guess in guesses:
        result = solver.Solve(program.prog, guess, settings)
        z = result.GetSolution(program.z)
        violated = program.violations(z)
        candidate = (len(violated), program.cost_and_gradient(z)[0], z, violated, result)
        if best is None or candidate[:2] < best[:2]:
            best = candidate
        if not violated:
            break
    _, _, z, violated, result = best
    plan = _shooting_plan(program, z, violated, _solver_status(options, result))
    plan.solve_time_s = time.perf_counter() - started
    return plan


def assemble_plan(
    request: BallRequest,
    options: PlannerOptions,
    hit: RacketHit,
    knots: KnotTrajectory,
    landing: np.ndarray,
    flight_time: float,
    violated: list[str],
    evaluations: int,
    solver_status: str,
    decision: np.ndarray,
) -> BallPlan:
    """The :class:`BallPlan` of a solution, with its honest status; both formulations."""
    landing_error = float(np.linalg.norm(landing[0:2] - request.target))
    time_error = flight_time - request.flight_time
    if violated:
        status = FAILED
        message = "the solver found no legal return; violated: " + ", ".join(violated)
    elif landing_error <= options.goal_tolerance and abs(time_error) <= options.time_tolerance:
        status, message = SOLVED, "the return meets the target"
    else:
        status = NEAREST_FEASIBLE
        message = (
            f"the target cannot be met; the nearest legal return lands {landing_error:.3f} m "
            f"from it, {time_error:+.3f} s from the requested flight time"
        )
    return BallPlan(
        status=status,
        message=message,
        request=request,
        options=options,
        hit=hit,
        knots=knots,
        landing_position=np.asarray(landing[0:3]).copy(),
        landing_time_after_hit=flight_time,
        landing_error_m=landing_error,
        time_error_s=time_error,
        violated_constraints=violated,
        evaluations=evaluations,
        solver_status=solver_status,
        decision=decision,
    )


def _shooting_plan(
    program: ShootingProgram, z: np.ndarray, violated: list[str], solver_status: str
) -> BallPlan:
    request, options, params = program.request, program.options, program.params
    roll = program.rollout(z)
    inc = program.incoming
    n = face_normal(z[ELEVATION], z[AZIMUTH])
    hit_time = inc.bounce_time + z[TAU]
    hit = RacketHit(
        time=float(hit_time),
        ball_position=roll.hit[0:3].copy(),
        ball_velocity_before=roll.hit[3:6].copy(),
        ball_spin_before=roll.hit[6:9].copy(),
        ball_velocity_after=roll.after[3:6].copy(),
        ball_spin_after=roll.after[6:9].copy(),
        racket_position=roll.hit[0:3] - params.ball.radius * n,
        racket_normal=n,
        racket_velocity=z[VR0:T_NET].copy(),
        elevation=float(z[ELEVATION]),
        azimuth=float(z[AZIMUTH]),
    )
    o = options
    times = [inc.before_time]
    states = [inc.before_state]
    phases = ["incoming"] * len(inc.before_time)
    for label, t0, step, steps, knots in [
        ("approach", inc.bounce_time, z[TAU] / o.hit_steps, o.hit_steps, roll.hit_states),
        ("return", hit_time, z[T_NET] / o.net_steps, o.net_steps, roll.return_states),
        (
            "descent",
            hit_time + z[T_NET],
            (z[T_FLIGHT] - z[T_NET]) / o.landing_steps,
            o.landing_steps,
            roll.descent_states,
        ),
    ]:
        times.append(t0 + step * np.arange(steps + 1))
        states.append(knots)  # "return" starts from the racket's reset state
        phases += [label] * (steps + 1)
    knots = KnotTrajectory(time=np.concatenate(times), state=np.vstack(states), phase=phases)
    return assemble_plan(
        request,
        options,
        hit,
        knots,
        roll.descent_states[-1],
        float(z[T_FLIGHT]),
        violated,
        program.evaluations,
        solver_status,
        z.copy(),
    )
