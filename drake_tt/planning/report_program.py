"""The report's formulation of the ball program: every knot is a decision variable.

Four phases of ``report_knots`` RK4 steps each — incoming (start → table bounce), approach
(bounce → hit), return (hit → net plane), descent (net plane → landing) — with one free
step length per phase (docs/design.md §4: one per knot gave ~6x more iterations), the racket's
face angles and velocity at the hit. Constraints, all named:

- ``initial_state``: the first knot is the measured ball;
- ``<phase>_dynamics``: RK4 defects, values and sparse Jacobians vectorised in numpy
  (:func:`drake_tt.core.flight.rk4_step`);
- ``table_guard`` / ``net_plane`` / ``landing_on_table``: the last knot of a phase lies on
  its guard (bounds on the knot);
- ``table_reset`` / ``racket_reset``: the first knot of the next phase is the reset map of
  the last one — AutoDiffXd straight through :mod:`drake_tt.core.physics`;
- the legal-return and playability constraints of :class:`ShootingProgram` (net clearance,
  opponent's half, face approach, workspace, racket speed, return above the table, the
  blade clear of the table top).

Costs are the same named terms as the shooting formulation.
"""

from __future__ import annotations

import time

import numpy as np
from pydrake.autodiffutils import ExtractGradient, ExtractValue, InitializeAutoDiff
from pydrake.solvers import MathematicalProgram

from drake_tt.core import flight, physics
from drake_tt.core.blade import blade_may_reach_table, blade_table_clearance
from drake_tt.core.params import Params
from drake_tt.planning.ball_types import (
    AZIMUTH,
    ELEVATION,
    T_FLIGHT,
    T_NET,
    TAU,
    VR0,
    BallPlan,
    BallRequest,
    KnotTrajectory,
    PlannerOptions,
    RacketHit,
    assemble_plan,
    face_normal,
    net_side_heights_of,
    racket_rotation,
)
from drake_tt.planning.shooting import ShootingProgram
from drake_tt.planning.solvers import make_solver, solver_status
from drake_tt.sim.incoming import IncomingBall

PHASES = ("incoming", "approach", "return", "descent")


class _EvaluationCounter:
    """Counts a constraint's evaluations with derivatives: the solvers' (SNOPT and
    IPOPT evaluate every constraint once, with its gradient, at each point they try;
    checks of a solution evaluate it without)."""

    def __init__(self) -> None:
        self.count = 0


def _defect_constraint(prog, states, step, params, name, counter=None):
    """RK4 defects s[k+1] − Φ(s[k], h) = 0 of one phase as one vectorised constraint;
    ``counter`` (an :class:`_EvaluationCounter`) sees every point it is evaluated at."""
    n = states.shape[0] - 1
    variables = np.concatenate([states.flatten(), [step]])
    size = variables.size

    def values_and_jacobian(z):
        return flight.rk4_defects(z[:-1].reshape(n + 1, 9), z[-1], params)

    def evaluate(z):
        if z.dtype == object:
            if counter is not None:
                counter.count += 1
            value, J = values_and_jacobian(ExtractValue(z)[:, 0])
            return InitializeAutoDiff(value, J @ ExtractGradient(z))[:, 0]
        return values_and_jacobian(z)[0]

    binding = prog.AddConstraint(
        evaluate, np.zeros(9 * n), np.zeros(9 * n), variables, description=name
    )
    pattern = []
    for k in range(n):
        for i in range(9):
            row = 9 * k + i
            pattern += [(row, 9 * (k + 1) + i)]
            pattern += [(row, 9 * k + j) for j in range(9)]
            pattern += [(row, size - 1)]
    binding.evaluator().SetGradientSparsityPattern(pattern)
    return binding


class ReportProgram:
    """The all-knots program for one request (see the module docstring)."""

    def __init__(
        self, request: BallRequest, params: Params, options: PlannerOptions, incoming: IncomingBall
    ):
        self.request, self.params, self.options, self.incoming = request, params, options, incoming
        N = options.report_knots
        self.N = N
        prog = self.prog = MathematicalProgram()
        self.knots = {p: prog.NewContinuousVariables(N + 1, 9, p) for p in PHASES}
        self.steps = prog.NewContinuousVariables(4, "h")
        self.angles = prog.NewContinuousVariables(2, "face")  # elevation, azimuth
        self.v_r = prog.NewContinuousVariables(3, "v_r")
        self._constraints()
        # numpy reports floating-point flags raised inside Drake's symbolic C++ code while
        # it builds the quadratic costs from object arrays; the costs are exact.
        with np.errstate(invalid="ignore"):
            self._costs()

    def _constraints(self) -> None:
        prog, o, params, N = self.prog, self.options, self.params, self.N
        geometry, r = params.geometry, params.ball.radius
        K = self.knots
        prog.AddBoundingBoxConstraint(
            self.request.initial_state, self.request.initial_state, K["incoming"][0]
        ).evaluator().set_description("initial_state")
        prog.AddBoundingBoxConstraint(1e-3, 0.25, self.steps).evaluator().set_description(
            "step_lengths"
        )
        prog.AddBoundingBoxConstraint(
            -o.max_face_angle, o.max_face_angle, self.angles
        ).evaluator().set_description("face_angles")
        prog.AddBoundingBoxConstraint(
            -o.max_racket_speed, o.max_racket_speed, self.v_r
        ).evaluator().set_description("racket_velocity")
        # The solvers' evaluations of the program: those of the first phase's dynamics.
        self.counter = _EvaluationCounter()
        for i, phase in enumerate(PHASES):
            counter = self.counter if i == 0 else None
            _defect_constraint(prog, K[phase], self.steps[i], params, f"{phase}_dynamics", counter)
        # Table guard on our half.
        bounce = K["incoming"][N]
        prog.AddBoundingBoxConstraint(
            [-geometry.half_length, -geometry.half_width, r],
            [0.0, geometry.half_width, r],
            bounce[0:3],
        ).evaluator().set_description("table_guard")

        def table_reset(z):
            v, w = physics.table_bounce(z[3:6], z[6:9], params)
            return z[9:18] - np.concatenate([z[0:3], v, w])

        prog.AddConstraint(
            table_reset,
            np.zeros(9),
            np.zeros(9),
            np.concatenate([bounce, K["approach"][0]]),
            description="table_reset",
        )
        hit = K["approach"][N]
        racket = np.concatenate([self.angles, self.v_r])

        def racket_reset(z):
            R = racket_rotation(z[9], z[10])
            v, w = physics.racket_bounce(z[3:6], z[6:9], R, z[11:14], params)
            return z[14:23] - np.concatenate([z[0:3], v, w])

        prog.AddConstraint(
            racket_reset,
            np.zeros(9),
            np.zeros(9),
            np.concatenate([hit, racket, K["return"][0]]),
            description="racket_reset",
        )

        def approach(z):
            n = face_normal(z[3], z[4])
            return np.array([n @ (z[0:3] - z[5:8])])

        prog.AddConstraint(
            approach,
            [-np.inf],
            [-o.min_approach_speed],
            np.concatenate([hit[3:6], racket]),
            description="ball_approaches_face",
        )
        w = o.workspace

        def workspace(z):
            return z[0:3] - r * face_normal(z[3], z[4])

        prog.AddConstraint(
            workspace,
            [w.x[0], w.y[0], w.z[0]],
            [w.x[1], w.y[1], w.z[1]],
            np.concatenate([hit[0:3], self.angles]),
            description="hit_in_workspace",
        )
        prog.AddConstraint(
            lambda v: np.array([v @ v]),
            [-np.inf],
            [o.max_racket_speed**2],
            self.v_r,
            description="racket_speed",
        )
        blade = params.racket.radius
        lower, upper = (w.x[0], w.y[0], w.z[0]), (w.x[1], w.y[1], w.z[1])
        if blade_may_reach_table(lower, upper, blade, geometry, o.table_clearance):

            def blade_above_table(z):
                n = face_normal(z[3], z[4])
                centre = z[0:3] - r * n
                value = blade_table_clearance(centre, n, blade, geometry, o.table_clearance)
                return np.array([value])

            prog.AddConstraint(
                blade_above_table,
                [0.0],
                [np.inf],
                np.concatenate([hit[0:3], self.angles]),
                description="blade_above_table",
            )
        net = K["return"][N]
        prog.AddBoundingBoxConstraint(0.0, 0.0, net[0]).evaluator().set_description("net_plane")
        reach = 0.5 * geometry.net_thickness + r
        prog.AddConstraint(
            lambda z: net_side_heights_of(z, reach, params),
            np.full(2, geometry.net_height + r + o.net_clearance),
            np.full(2, np.inf),
            net,
            description="net_clearance",
        )
        prog.AddLinearEqualityConstraint(
            np.hstack([np.eye(9), -np.eye(9)]), np.zeros(9), np.concatenate([net, K["descent"][0]])
        ).evaluator().set_description("net_continuity")
        landing = K["descent"][N]
        m = o.line_margin
        prog.AddBoundingBoxConstraint(
            [m, -geometry.half_width + m, r],
            [geometry.half_length - m, geometry.half_width - m, r],
            landing[0:3],
        ).evaluator().set_description("landing_in_opponent_half")
        for phase in ("return", "descent"):
            prog.AddBoundingBoxConstraint(r, np.inf, K[phase][1:N, 2]).evaluator().set_description(
                "return_above_table"
            )
        # The ball keeps travelling towards the opponent after the hit.
        prog.AddBoundingBoxConstraint(0.0, np.inf, K["return"][:, 3]).evaluator().set_description(
            "return_forward"
        )

    def _costs(self) -> None:
        prog, o, w, N = self.prog, self.options, self.options.weights, self.N
        landing = self.knots["descent"][N]
        goal = landing[0:2] - self.request.target
        prog.AddQuadraticCost(w.landing_position * (goal @ goal), is_convex=True)
        flight_time = N * (self.steps[2] + self.steps[3]) - self.request.flight_time
        prog.AddQuadraticCost(w.flight_time * flight_time * flight_time, is_convex=True)
        weight_h = w.racket_state if o.cost == "report" else w.step_lengths
        prog.AddQuadraticCost(weight_h * N * (self.steps @ self.steps), is_convex=True)
        if o.cost == "report":
            hit = self.knots["approach"][N]
            r = self.params.ball.radius

            def racket_state(z):
                from pydrake.math import RollPitchYaw_, RotationMatrix_

                p_r = z[0:3] - r * face_normal(z[3], z[4])
                R = racket_rotation(z[3], z[4])
                if z.dtype == object:
                    from pydrake.autodiffutils import AutoDiffXd

                    rpy = RollPitchYaw_[AutoDiffXd](RotationMatrix_[AutoDiffXd](R)).vector()
                else:
                    from pydrake.math import RollPitchYaw, RotationMatrix

                    rpy = RollPitchYaw(RotationMatrix(np.asarray(R, dtype=float))).vector()
                return w.racket_state * (p_r @ p_r + rpy @ rpy + z[5:8] @ z[5:8])

            prog.AddCost(racket_state, np.concatenate([hit[0:3], self.angles, self.v_r]))
        else:
            prog.AddQuadraticCost(w.racket_velocity * (self.v_r @ self.v_r), is_convex=True)
            prog.AddQuadraticCost(w.face_angles * (self.angles @ self.angles), is_convex=True)

    def initial_guess(self, shooting_guess: np.ndarray) -> np.ndarray:
        """Knots from rollouts of a shooting formulation's decision vector (its solution
        or its initial guess), with N steps a phase."""
        N, params, inc = self.N, self.params, self.incoming
        guess = np.zeros(self.prog.num_vars())

        def put(variables, values):
            for var, value in zip(np.ravel(variables), np.ravel(values), strict=True):
                guess[self.prog.FindDecisionVariableIndex(var)] = value

        z = shooting_guess
        h1 = inc.bounce_time / N
        incoming = flight.rollout(inc.initial_state, h1, N, params)[0]
        incoming[-1] = inc.state_before_bounce
        put(self.knots["incoming"], incoming)
        approach = flight.rollout(inc.state_after_bounce, z[TAU] / N, N, params)[0]
        put(self.knots["approach"], approach)
        R = racket_rotation(z[ELEVATION], z[AZIMUTH])
        v, w = physics.racket_bounce(approach[-1, 3:6], approach[-1, 6:9], R, z[VR0:T_NET], params)
        after = np.concatenate([approach[-1, 0:3], v, w])
        ret = flight.rollout(after, z[T_NET] / N, N, params)[0]
        put(self.knots["return"], ret)
        descent = flight.rollout(ret[-1], (z[T_FLIGHT] - z[T_NET]) / N, N, params)[0]
        put(self.knots["descent"], descent)
        put(self.steps, [h1, z[TAU] / N, z[T_NET] / N, (z[T_FLIGHT] - z[T_NET]) / N])
        put(self.angles, z[ELEVATION:VR0])
        put(self.v_r, z[VR0:T_NET])
        return guess


def solve_report_program(
    request: BallRequest,
    params: Params,
    options: PlannerOptions,
    incoming: IncomingBall,
    warm_start: BallPlan | None,
    started: float,
    start_from_shooting: bool = True,
) -> BallPlan:
    """Solves the all-knots program. Without a warm start its knots start from the
    shooting formulation's solution, or with ``start_from_shooting=False`` from rollouts
    of the shooting formulation's heuristic initial guess (~25x slower at 52 knots)."""
    program = ReportProgram(request, params, options, incoming)
    solver, settings = make_solver(options)
    if (
        warm_start is not None
        and warm_start.decision is not None
        and (warm_start.decision.size == program.prog.num_vars())
    ):
        guess = warm_start.decision
    else:
        # The knots of the shooting formulation's solution (its few variables solve in
        # milliseconds): the all-knots program then starts on a consistent trajectory
        # near its own optimum (README, "Scaling").
        shooting = ShootingProgram(request, params, options, incoming)
        z = shooting.initial_guess()
        if start_from_shooting:
            solved = solver.Solve(shooting.prog, z, settings)
            if not shooting.violations(solved.GetSolution(shooting.z)):
                z = solved.GetSolution(shooting.z)
        guess = program.initial_guess(z)
    prog, N = program.prog, program.N
    result = solver.Solve(prog, guess, settings)
    violated = sorted(set(result.GetInfeasibleConstraintNames(prog, 1e-6)))
    if violated:
        # SNOPT's feasibility test is scaled: a solution it calls optimal can leave ~1e-6
        # absolute in a defect; one more solve from there removes it (or it stays failed).
        _, tight = make_solver(options, feasibility=1e-10)
        result = solver.Solve(prog, result.GetSolution(), tight)
        violated = sorted(set(result.GetInfeasibleConstraintNames(prog, 1e-6)))
    solution = result.GetSolution()
    knots = {p: result.GetSolution(program.knots[p]) for p in PHASES}
    steps = result.GetSolution(program.steps)
    elevation, azimuth = result.GetSolution(program.angles)
    v_r = result.GetSolution(program.v_r)
    hit_state = knots["approach"][N]
    after = knots["return"][0]
    n = face_normal(elevation, azimuth)
    hit_time = N * (steps[0] + steps[1])
    hit = RacketHit(
        time=float(hit_time),
        ball_position=hit_state[0:3].copy(),
        ball_velocity_before=hit_state[3:6].copy(),
        ball_spin_before=hit_state[6:9].copy(),
        ball_velocity_after=after[3:6].copy(),
        ball_spin_after=after[6:9].copy(),
        racket_position=hit_state[0:3] - params.ball.radius * n,
        racket_normal=n,
        racket_velocity=v_r.copy(),
        elevation=float(elevation),
        azimuth=float(azimuth),
    )
    starts = np.concatenate([[0.0], np.cumsum(N * steps)])
    trajectory = KnotTrajectory(
        time=np.concatenate([starts[i] + steps[i] * np.arange(N + 1) for i in range(4)]),
        state=np.vstack([knots[p] for p in PHASES]),
        phase=[p for p in PHASES for _ in range(N + 1)],
    )
    plan = assemble_plan(
        request,
        options,
        hit,
        trajectory,
        knots["descent"][N],
        float(N * (steps[2] + steps[3])),
        violated,
        program.counter.count,
        solver_status(options, result),
        solution,
    )
    plan.solve_time_s = time.perf_counter() - started
    return plan
