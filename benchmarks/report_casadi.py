"""The report's ball program (§III-B) as the report's final code did it: CasADi + IPOPT
with exact Hessians. The baseline the benchmarks compare drake_tt against.

Written from the report (not from its code, which is not available here):

- decision variables: ball states X ∈ R^{12×N} (position, orientation, velocity, angular
  velocity), one step length per knot h ∈ R^N, the racket state x_r ∈ R^12 (position,
  Euler angles, velocity, angular velocity);
- modes: flight until n1, table contact at n1, flight to n2, racket contact at n2,
  flight to N where the ball lands (N = 3 × 50 knots, as in the prototype of
  docs/references.md);
- dynamics x^{k+1} = f_k(x^k, h^k): one RK4 step of eq. 1, the reset map applied first
  at k = n1 (table, docs/design.md §2 with the rolling cap) and k = n2 (racket, docs/design.md §2's
  corrected eqs. 9-17 with R from x_r's Euler angles, v_r its velocity);
- guards: z^{n1} = r; the ball touches the face at n2 (p^{n2} = p_r + r n); z^N = r;
- constraints: x^0 = x_IC; ‖r^{n2} − r_m‖ ≤ 0.6 (the workspace sphere, centred here on
  drake_tt's hitting volume); h > 0;
- cost 10 ‖r^N_xy − r_g‖² + 10 (Σ_{i=n2}^{N} h^i − t_g)² + x_rᵀ x_r + hᵀ h.

Like the report it has no net or landing-area constraints; the benchmark reports how often
its result is nevertheless a legal return. The initial guess is as good as drake_tt's:
the predicted incoming flight and the same analytic return.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import casadi as ca
import numpy as np

from drake_tt.core import flight
from drake_tt.core.params import Params
from drake_tt.planning.ball_program import (
    AZIMUTH,
    ELEVATION,
    T_FLIGHT,
    TAU,
    VR0,
    BallRequest,
    PlannerOptions,
    ShootingProgram,
    racket_rotation,
)
from drake_tt.robot.cell import default_hitting_volume
from drake_tt.sim.incoming import predict_incoming

KNOTS_PER_PHASE = 50


def _flight(x, p: Params):
    v, w = x[6:9], x[9:12]
    speed = ca.sqrt(ca.sumsqr(v))
    a = -p.ball.drag_coefficient * speed * v + p.ball.magnus_coefficient * ca.cross(w, v)
    a = a - ca.vertcat(0, 0, p.gravity)
    # State: position, orientation (integrated spin, for rendering), velocity, spin.
    return ca.vertcat(v, w, a, ca.DM.zeros(3))


def _rk4(x, h, p):
    k1 = _flight(x, p)
    k2 = _flight(x + h / 2 * k1, p)
    k3 = _flight(x + h / 2 * k2, p)
    k4 = _flight(x + h * k3, p)
    return x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)


def _bounce(u, w, alpha, restitution, p):
    """The table map of eqs. 4-7 in a frame whose z is the contact normal."""
    r = p.ball.radius
    gain = alpha * p.ball.mass * r / p.ball.inertia
    u_after = ca.vertcat(
        (1 - alpha) * u[0] + alpha * r * w[1],
        (1 - alpha) * u[1] - alpha * r * w[0],
        -restitution * u[2],
    )
    w_after = ca.vertcat(
        -gain * u[1] + (1 - gain * r) * w[0], gain * u[0] + (1 - gain * r) * w[1], w[2]
    )
    return u_after, w_after


def _table_reset(x, p):
    v, w = x[6:9], x[9:12]
    r = p.ball.radius
    slip = ca.sqrt((v[0] - r * w[1]) ** 2 + (v[1] + r * w[0]) ** 2 + 1e-18)
    alpha = ca.fmin(p.table.friction * (1 + p.table.restitution) * ca.fabs(v[2]) / slip, 0.4)
    v2, w2 = _bounce(v, w, alpha, p.table.restitution, p)
    return ca.vertcat(x[0:6], v2, w2)


def _rotation_rpy(rpy):
    cr, sr = ca.cos(rpy[0]), ca.sin(rpy[0])
    cp, sp = ca.cos(rpy[1]), ca.sin(rpy[1])
    cy, sy = ca.cos(rpy[2]), ca.sin(rpy[2])
    return ca.vertcat(
        ca.horzcat(cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr),
        ca.horzcat(sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr),
        ca.horzcat(-sp, cp * sr, cp * cr),
    )


def _racket_reset(x, racket, p):
    R = _rotation_rpy(racket[3:6])
    v_r = racket[6:9]
    u = R.T @ (x[6:9] - v_r)
    w = R.T @ x[9:12]
    alpha = p.racket.impulse_coefficient / p.ball.mass
    u2, w2 = _bounce(u, w, alpha, p.racket.restitution, p)
    return ca.vertcat(x[0:6], R @ u2 + v_r, R @ w2)


@dataclass
class BaselineResult:
    success: bool
    status: str
    solve_time_s: float  # IPOPT's own time (t_wall_total), problem set-up excluded
    build_time_s: float
    iterations: int
    landing: np.ndarray
    flight_time: float
    racket_position: np.ndarray
    racket_normal: np.ndarray


def solve_report_baseline(
    request: BallRequest, params: Params, knots_per_phase: int = KNOTS_PER_PHASE
) -> BaselineResult:
    """Builds the NLP with SX expressions (CasADi's fastest for scalar-heavy graphs) and
    solves it with IPOPT using exact Hessians (CasADi's default)."""
    built = time.perf_counter()
    n = knots_per_phase
    N = 3 * n
    n1, n2 = n, 2 * n
    r = params.ball.radius
    X = ca.SX.sym("X", 12, N + 1)
    h = ca.SX.sym("h", N)
    racket = ca.SX.sym("x_r", 12)
    x0 = np.concatenate([request.initial_state[0:3], np.zeros(3), request.initial_state[3:9]])
    g, lbg, ubg = [], [], []

    def equal(expr):
        g.append(expr)
        lbg.append(np.zeros(expr.shape[0]))
        ubg.append(np.zeros(expr.shape[0]))

    equal(X[:, 0] - x0)
    for k in range(N):
        x = X[:, k]
        if k == n1:
            x = _table_reset(x, params)
        elif k == n2:
            x = _racket_reset(x, racket, params)
        equal(X[:, k + 1] - _rk4(x, h[k], params))
    equal(X[2, n1] - r)
    normal = _rotation_rpy(racket[3:6])[:, 2]
    equal(X[0:3, n2] - racket[0:3] - r * normal)
    equal(X[2, N] - r)
    g.append(ca.sumsqr(X[0:3, n2] - default_hitting_volume().center))
    lbg.append([-np.inf])
    ubg.append([0.6**2])
    goal = X[0:2, N] - request.target
    cost = 10 * ca.sumsqr(goal) + 10 * (ca.sum1(h[n2:N]) - request.flight_time) ** 2
    cost = cost + ca.sumsqr(racket) + ca.sumsqr(h)
    variables = ca.vertcat(ca.vec(X), h, racket)
    nlp = {"x": variables, "f": cost, "g": ca.vertcat(*g)}
    solver = ca.nlpsol(
        "report",
        "ipopt",
        nlp,
        {"print_time": False, "ipopt": {"print_level": 0, "max_iter": 1000, "sb": "yes"}},
    )
    lbx = np.full(variables.shape[0], -np.inf)
    ubx = np.full(variables.shape[0], np.inf)
    lbx[12 * (N + 1) : 12 * (N + 1) + N] = 1e-4  # h > 0
    guess = _initial_guess(request, params, n)
    build_time = time.perf_counter() - built
    started = time.perf_counter()
    solution = solver(x0=guess, lbx=lbx, ubx=ubx, lbg=np.concatenate(lbg), ubg=np.concatenate(ubg))
    solve_time = time.perf_counter() - started
    stats = solver.stats()
    z = np.array(solution["x"]).ravel()
    Xs = z[: 12 * (N + 1)].reshape(N + 1, 12).T  # vec() is column-major
    hs = z[12 * (N + 1) : 12 * (N + 1) + N]
    rs = z[12 * (N + 1) + N :]
    Rs = np.array(ca.DM(_rotation_rpy(ca.DM(rs[3:6]))))
    return BaselineResult(
        success=bool(stats.get("success", False)),
        status=str(stats.get("return_status")),
        solve_time_s=solve_time,
        build_time_s=build_time,
        iterations=int(stats.get("iter_count", -1)),
        landing=Xs[0:3, N],
        flight_time=float(np.sum(hs[n2:N])),
        racket_position=rs[0:3],
        racket_normal=Rs[:, 2],
    )


def _initial_guess(request, params, n) -> np.ndarray:
    """The predicted incoming flight and drake_tt's analytic return guess, as the
    decision vector [vec(X), h, x_r]."""
    from pydrake.math import RollPitchYaw, RotationMatrix

    from drake_tt.core import physics

    incoming = predict_incoming(request.initial_state, params)
    shooting = ShootingProgram(request, params, PlannerOptions(), incoming)
    z = shooting.initial_guess()
    h1 = incoming.bounce_time / n
    phase1 = flight.rollout(incoming.initial_state, h1, n, params)[0]
    phase1[-1] = incoming.state_before_bounce
    phase2 = flight.rollout(incoming.state_after_bounce, z[TAU] / n, n, params)[0]
    R = np.asarray(racket_rotation(z[ELEVATION], z[AZIMUTH]), dtype=float)
    v_r = z[VR0 : VR0 + 3]
    v, w = physics.racket_bounce(phase2[-1, 3:6], phase2[-1, 6:9], R, v_r, params)
    after = np.concatenate([phase2[-1, 0:3], v, w])
    h3 = z[T_FLIGHT] / n
    phase3 = flight.rollout(after, h3, n, params)[0]
    states = np.vstack([phase1, phase2[1:], phase3[1:]])
    X = np.zeros((12, 3 * n + 1))
    X[0:3] = states[:, 0:3].T
    X[6:12] = states[:, 3:9].T
    steps = np.concatenate([np.full(n, h1), np.full(n, z[TAU] / n), np.full(n, h3)])
    rpy = RollPitchYaw(RotationMatrix(R)).vector()
    p_r = phase2[-1, 0:3] - params.ball.radius * R[:, 2]
    racket = np.concatenate([p_r, rpy, v_r, np.zeros(3)])
    return np.concatenate([X.T.ravel(), steps, racket])
