"""The ball simulator: a Drake ``LeafSystem`` with witness functions for every contact.

The ball flies by eq. 1 (:func:`drake_tt.core.physics.flight_acceleration`) as continuous
state. Witness functions find each contact to within ~10 ns (Drake isolates witness zeros
to 1 % of the context's accuracy) and unrestricted-update events apply the reset maps of
:mod:`drake_tt.core.physics`.

Besides flight the ball has two contact modes on the table (``docs/design.md`` §3): a
bounce whose normal speed after the reset is below :data:`CONTACT_SPEED` (or restitution
0) leaves the ball *on* the table, sliding with Coulomb friction until its contact point
stops slipping, then rolling. In contact the ball is held at distance r from the table
(over the playing surface p_z = r, v_z = 0; past an edge it pivots about the edge) and
leaves when the normal force it needs falls to zero. A rolling ball slower than
:data:`REST_SPEED` on the surface is at rest and ends the run.

The simulator's mode and its contact log live in the Context (abstract state), so one
diagram can be simulated many times, or in parallel from cloned contexts.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field, replace

import numpy as np
from pydrake.common.eigen_geometry import Quaternion
from pydrake.common.value import AbstractValue
from pydrake.math import RotationMatrix
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import (
    BasicVector,
    Context,
    DiagramBuilder,
    EventStatus,
    LeafSystem,
    State,
    UnrestrictedUpdateEvent,
    WitnessFunctionDirection,
)
from pydrake.systems.primitives import LogVectorOutput

from drake_tt.core import physics
from drake_tt.core.geometry import disc_distance, net_box, table_top_box
from drake_tt.core.params import Params

BALL_STATE_SIZE = 9
RACKET_STATE_SIZE = 13


class EventKind(str, enum.Enum):
    """What happened to the ball, as reported in events and the CLI's JSON."""

    TABLE = "table"  # a bounce on the table (detail: surface, edge, side, underside)
    RACKET = "racket"  # a bounce on the racket (detail: front, back, rim)
    ROLL = "roll"  # the ball stays on the table (detail: sliding, rolling)
    LEAVE = "leave"  # the ball leaves the table it was on (detail: edge, lift)
    NET = "net"  # the ball touched the net; ends the run
    FLOOR = "floor"  # the ball reached the floor; ends the run
    REST = "rest"  # the ball came to rest on the table; ends the run

    def __str__(self) -> str:
        return self.value


class BallMode(str, enum.Enum):
    FLIGHT = "flight"
    SLIDING = "sliding"  # on the table, its contact point slipping (Coulomb friction)
    ROLLING = "rolling"  # on the table, its contact point at rest

    def __str__(self) -> str:
        return self.value


END_KINDS = (EventKind.NET, EventKind.FLOOR, EventKind.REST)

# A bounce that leaves the ball with a normal speed below this stays on the table: it
# would rise 0.13 mm at most (v^2 / 2g), far below anything the model resolves, and an
# endless chain of ever-smaller bounces (which sums to a finite time) would follow.
CONTACT_SPEED = 0.05  # m/s
# A ball rolling slower than this on the playing surface is at rest.
REST_SPEED = 1e-3  # m/s
# Slip below this counts as rolling when the ball comes onto the table.
_ROLLING_SLIP = 1e-7  # m/s
# The ball counts as touching the table when its surface is this close to it.
_TOUCHING = 1e-7  # m
# On leaving the table the ball is placed this far off it, so its table witness starts
# positive and the next contact is caught.
_LIFT_GAP = 1e-9  # m

# Rate (1/s) at which a drift off the contact constraint |p − c| = r decays.
_CONSTRAINT_RATE = 200.0

# Documented physical ranges: what the simulator resolves, and what play produces.
# The fastest recorded smash is ~31 m/s (about 112 km/h); heavy loops reach ~150 rev/s.
MAX_BALL_SPEED = 40.0  # m/s
MAX_SPIN = 1000.0  # rad/s
MAX_RACKET_SPEED = 15.0  # m/s
# A run's trajectory samples (duration x sample rate) are capped; 10^5 samples are ~20 MB
# of JSON.
MAX_SAMPLES = 100_000


@dataclass(frozen=True)
class RacketState:
    """Pose and velocity of the racket frame R (origin at the blade's centre, z = face normal).

    Vector layout (the simulator's ``racket_state`` input port, 13 values):
    [p_WR (3, m), quaternion of R_WR (w, x, y, z), v_WR (3, m/s), ω_WR (3, rad/s)].
    """

    position: np.ndarray  # p_WR, m
    rotation: np.ndarray  # R_WR, 3x3
    velocity: np.ndarray = field(default_factory=lambda: np.zeros(3))  # v_WR, m/s
    angular_velocity: np.ndarray = field(default_factory=lambda: np.zeros(3))  # ω_WR, rad/s

    @property
    def normal(self) -> np.ndarray:
        """The face normal, R_WR's z axis."""
        return np.asarray(self.rotation)[:, 2]

    def point_velocity(self, point: np.ndarray) -> np.ndarray:
        """World velocity of the racket's material point at ``point`` (m/s)."""
        return self.velocity + np.cross(self.angular_velocity, point - self.position)

    def as_vector(self) -> np.ndarray:
        q = RotationMatrix(np.asarray(self.rotation, dtype=float)).ToQuaternion()
        return np.concatenate(
            [self.position, [q.w(), q.x(), q.y(), q.z()], self.velocity, self.angular_velocity]
        )

    @staticmethod
    def from_vector(vector: np.ndarray) -> RacketState:
        q = np.asarray(vector[3:7], dtype=float)
        rotation = RotationMatrix(Quaternion(q / np.linalg.norm(q))).matrix()
        return RacketState(
            position=np.array(vector[0:3]),
            rotation=rotation,
            velocity=np.array(vector[7:10]),
            angular_velocity=np.array(vector[10:13]),
        )


@dataclass(frozen=True)
class ContactEvent:
    """One event of the ball, with the ball's state just before and just after it.

    ``detail`` says where or how: for a table bounce "surface", "edge", "side" or
    "underside"; for the racket "front", "back" or "rim"; for ``roll`` "sliding" or
    "rolling"; for ``leave`` "edge" or "lift"; empty for net, floor and rest (which end
    the run).
    """

    kind: EventKind
    time: float  # s
    position: np.ndarray  # ball centre, m
    velocity_before: np.ndarray
    velocity_after: np.ndarray
    spin_before: np.ndarray
    spin_after: np.ndarray
    detail: str = ""

    def as_dict(self) -> dict:
        return {
            "kind": self.kind.value,
            "detail": self.detail,
            "time": self.time,
            "position": self.position.tolist(),
            "velocity_before": self.velocity_before.tolist(),
            "velocity_after": self.velocity_after.tolist(),
            "spin_before": self.spin_before.tolist(),
            "spin_after": self.spin_after.tolist(),
        }


@dataclass(frozen=True)
class BallLog:
    """The simulator's abstract state: the ball's mode, the slip direction a sliding
    ball started with (its rolling witness), and every event so far."""

    mode: BallMode = BallMode.FLIGHT
    slip_direction: tuple[float, float, float] = (0.0, 0.0, 0.0)
    events: tuple[ContactEvent, ...] = ()


@dataclass(frozen=True)
class _Contact:
    """Where a ball touching the table touches it."""

    point: np.ndarray  # nearest point of the table top, m
    normal: np.ndarray  # from that point to the ball centre
    free_axes: np.ndarray  # 1 along the axes the contact point can slide (face: x, y)


class BallSimulator(LeafSystem):
    """Flight and contacts of one table-tennis ball.

    Continuous state (9): [p_WB (3, m), v_WB (3, m/s), ω_WB (3, rad/s)] in the world frame.
    Abstract state: a :class:`BallLog` (mode and events), read with :meth:`log`.

    Input port ``racket_state`` (13, optional — leave unconnected for no racket): the racket
    frame's pose and velocity, laid out as in :class:`RacketState`.

    Output port ``ball_state`` (9): the continuous state.

    Witness functions (all trigger when their guard goes from positive to non-positive):
      - table (flight): distance from the ball centre to the table top minus r. Over the
        surface this is p_z − r; at an edge or underneath it is the distance to the
        nearest point, so the bounce is about that point's normal. A bounce that leaves
        the ball slower than :data:`CONTACT_SPEED` off the table puts it in contact.
      - racket: distance from the ball centre to the blade disc minus r, while the input is
        connected. Applies :func:`physics.racket_bounce` in the racket frame (front face),
        flipped (back face) or in the rim's normal frame.
      - net: distance to the net (posts included) minus r. Ends the run.
      - floor (flight): p_z − r − z_floor. Ends the run.
      - leave (on the table): the normal force per unit mass; at zero the ball leaves the
        table (at an edge, or lifted by the Magnus force).
      - rolling (sliding): the slip along its initial direction; at zero the ball rolls.
      - rest (rolling): speed − :data:`REST_SPEED`; on the surface this ends the run.
    """

    def __init__(self, params: Params, step_bound: float | None = 1e-3):
        """``step_bound`` (s): a no-op periodic event at this period keeps every
        integrator step this short even in a Simulator whose maximum step was left at
        its default, so that no contact is stepped over at speeds up to ~40 m/s (see
        :func:`resolving_max_step` for faster rackets). ``None`` leaves the step to the
        integrator's settings."""
        super().__init__()
        if step_bound is not None:
            self.DeclarePeriodicPublishEvent(step_bound, 0.0, self._StepBound)
        self._params = params
        self._table_box = table_top_box(params.geometry)
        self._table_lo = np.subtract(self._table_box.center, self._table_box.half_size)
        self._table_hi = np.add(self._table_box.center, self._table_box.half_size)
        self._net_box = net_box(params.geometry)
        self._radius = params.ball.radius
        ball = params.ball
        # 1 + m r^2 / I: how much harder a rolling ball is to accelerate than a sliding one.
        self._rolling_factor = 1.0 + ball.mass * ball.radius**2 / ball.inertia
        self._spin_gain = ball.mass * ball.radius / ball.inertia
        self._kernel_constants = (
            tuple(self._table_lo.tolist()),
            tuple(self._table_hi.tolist()),
            ball.radius,
            params.gravity,
            ball.drag_coefficient,
            ball.magnus_coefficient,
            params.table.friction,
            self._rolling_factor,
            self._spin_gain,
            _CONSTRAINT_RATE,
        )
        self.DeclareContinuousState(BALL_STATE_SIZE)
        self._log_index = self.DeclareAbstractState(AbstractValue.Make(BallLog()))
        self._racket_port = self.DeclareVectorInputPort("racket_state", RACKET_STATE_SIZE)
        self.DeclareVectorOutputPort(
            "ball_state",
            BasicVector(BALL_STATE_SIZE),
            self._CalcBallState,
            prerequisites_of_calc={self.xc_ticket()},
        )
        self.DeclareInitializationUnrestrictedUpdateEvent(self._Initialize)
        below = WitnessFunctionDirection.kPositiveThenNonPositive

        def witness(name, guard, handler):
            return self.MakeWitnessFunction(name, below, guard, UnrestrictedUpdateEvent(handler))

        table = witness("table", self._TableGuard, self._OnTable)
        net = witness("net", self._NetGuard, self._OnNet)
        floor = witness("floor", self._FloorGuard, self._OnFloor)
        leave = witness("leave", self._LeaveGuard, self._OnLeave)
        rolling = witness("rolling", self._RollingGuard, self._OnRolling)
        rest = witness("rest", self._RestGuard, self._OnRest)
        self._witnesses = {
            BallMode.FLIGHT: [table, net, floor],
            BallMode.SLIDING: [net, leave, rolling],
            BallMode.ROLLING: [net, leave, rest],
        }
        self._racket_witness = witness("racket", self._RacketGuard, self._OnRacket)

    @property
    def params(self) -> Params:
        return self._params

    def _StepBound(self, context):
        return EventStatus.DidNothing()

    def get_racket_input_port(self):
        return self._racket_port

    def set_ball_state(self, context: Context, state: np.ndarray) -> None:
        """Sets the ball's state and clears its log (the mode is found at initialisation)."""
        context.SetContinuousState(np.asarray(state, dtype=float))
        context.get_mutable_abstract_state(self._log_index).set_value(BallLog())

    def log(self, context: Context) -> BallLog:
        """The mode and the events of the run in ``context`` (this system's context)."""
        return context.get_abstract_state(self._log_index).get_value()

    def events(self, context: Context) -> list[ContactEvent]:
        return list(self.log(context).events)

    # -- dynamics ---------------------------------------------------------------------

    def _mode(self, context) -> BallMode:
        return context.get_abstract_state(self._log_index).get_value().mode

    def DoCalcTimeDerivatives(self, context, derivatives):
        x = context.get_continuous_state_vector().CopyToVector()
        mode = self._mode(context)
        if mode == BallMode.FLIGHT:
            xdot = physics.ball_state_derivative(x, self._params)
        else:
            log = context.get_abstract_state(self._log_index).get_value()
            xdot = self._contact_derivative(x, mode, log.slip_direction)[0]
        derivatives.get_mutable_vector().SetFromVector(xdot)

    def _CalcBallState(self, context, output):
        output.SetFromVector(context.get_continuous_state_vector().CopyToVector())

    def DoGetWitnessFunctions(self, context):
        witnesses = self._witnesses[self._mode(context)]
        if self._racket_port.HasValue(context):
            return witnesses + [self._racket_witness]
        return witnesses

    # -- contact with the table -------------------------------------------------------

    def _contact(self, p: np.ndarray) -> _Contact:
        point = np.clip(p, self._table_lo, self._table_hi)
        offset = p - point
        distance = float(np.linalg.norm(offset))
        normal = offset / distance if distance > 0.0 else np.array([0.0, 0.0, 1.0])
        # On the boundary of a face (a ball exactly at an edge line) the face holds.
        free = ((p >= self._table_lo) & (p <= self._table_hi)).astype(float)
        return _Contact(point, normal, free)

    def _contact_derivative(
        self, x: np.ndarray, mode: BallMode, slip_direction=(0.0, 0.0, 0.0)
    ) -> tuple[np.ndarray, float]:
        """:meth:`contact_derivative_reference` in scalar arithmetic (~10x faster; the
        tests hold the two equal)."""
        xdot, normal_force = _contact_kernel(
            tuple(x.tolist()),
            mode == BallMode.SLIDING,
            tuple(slip_direction),
            self._kernel_constants,
        )
        return np.array(xdot), normal_force

    def contact_derivative_reference(
        self, x: np.ndarray, mode: BallMode, slip_direction=(0.0, 0.0, 0.0)
    ) -> tuple[np.ndarray, float]:
        """ẋ of a ball held on the table, and the normal force per unit mass N (m/s²).

        The ball's centre stays at distance r from its contact point: on the surface it
        moves in the plane z = r; past an edge the contact normal turns about the edge at
        the rate ṅ = w / r, w being the velocity across the edge. Sliding: friction
        −μ N along the slip. Rolling: the friction that keeps the contact point at rest,
        f = ((r ω × ṅ)_t − a_t) / (1 + m r²/I). The friction's torque turns the ball.
        ``slip_direction``: the slip a sliding ball started with (unused when rolling)."""
        p, v, w = x[0:3], x[3:6], x[6:9]
        r = self._radius
        contact = self._contact(p)
        n = contact.normal
        a_free = physics.flight_acceleration(v, w, self._params)
        v_t = v - (v @ n) * n
        across = v_t - v_t * contact.free_axes
        n_dot = across / r
        # The normal force that keeps the ball at distance r, with Baumgarte terms that
        # pull back any drift of the distance and of the normal speed (zero on the face).
        gap = float(np.linalg.norm(p - contact.point)) - r
        beta = _CONSTRAINT_RATE
        normal_force = -(across @ across) / r - a_free @ n - 2.0 * beta * (v @ n) - beta**2 * gap
        if mode == BallMode.SLIDING:
            # Friction opposes the slip the slide started with. (Following the slip's own
            # direction would flip the force where the slip crosses zero, and no error-
            # controlled step could cross it; the rolling witness ends the slide there,
            # and the rolling impulse removes what little slip is left across it.)
            s = np.asarray(slip_direction) - (np.asarray(slip_direction) @ n) * n
            size = float(np.linalg.norm(s))
            friction = (
                -self._params.table.friction * max(normal_force, 0.0) * s / size
                if size > 0.0
                else np.zeros(3)
            )
        else:
            needed = r * np.cross(w, n_dot) - a_free
            friction = (needed - (needed @ n) * n) / self._rolling_factor
        a = a_free + normal_force * n + friction
        w_dot = -self._spin_gain * np.cross(n, friction)
        return np.concatenate([v, a, w_dot]), float(normal_force)

    def _classify(self, n: np.ndarray) -> str:
        if n[2] > 1.0 - 1e-9:
            return "surface"
        if n[2] < -(1.0 - 1e-9):
            return "underside"
        if abs(n[2]) < 1e-9:
            return "side"
        return "edge"

    def _settle(self, time: float, x: np.ndarray, log: BallLog) -> tuple[np.ndarray, BallLog]:
        """The state and log after the ball's contact with the table at ``time`` is
        resolved: a bounce when it approaches the table, then contact (sliding or rolling)
        when the normal speed left is below :data:`CONTACT_SPEED` and the table must push,
        flight otherwise. A ball at rest on the surface gets a ``rest`` event."""
        events = list(log.events)
        p, v, w = x[0:3].copy(), x[3:6].copy(), x[6:9].copy()
        contact = self._contact(p)
        n = contact.normal
        if v @ n < 0.0:
            R_WC = physics.frame_from_normal(n)
            v_c, w_c = physics.table_bounce(R_WC.T @ v, R_WC.T @ w, self._params)
            v_new, w_new = R_WC @ v_c, R_WC @ w_c
            events.append(_event(EventKind.TABLE, time, p, v, v_new, w, w_new, self._classify(n)))
            v, w = v_new, w_new
        mode = BallMode.FLIGHT
        slip_direction = (0.0, 0.0, 0.0)
        if v @ n < CONTACT_SPEED:
            v_held = v - (v @ n) * n
            x_held = np.concatenate([contact.point + self._radius * n, v_held, w])
            _, normal_force = self._contact_derivative(x_held, BallMode.ROLLING)
            if normal_force > 0.0:
                p, v_before, w_before = x_held[0:3], v.copy(), w.copy()
                v = v_held
                slip = v - self._radius * np.cross(w, n)
                slip_t = slip - (slip @ n) * n
                if np.linalg.norm(slip_t) <= _ROLLING_SLIP:
                    mode = BallMode.ROLLING
                    v, w = self._roll(n, v, w)
                else:
                    mode = BallMode.SLIDING
                    slip_direction = tuple(slip_t / np.linalg.norm(slip_t))
                events.append(_event(EventKind.ROLL, time, p, v_before, v, w_before, w, mode.value))
                if mode == BallMode.ROLLING and self._at_rest(n, v):
                    events.append(_event(EventKind.REST, time, p, v, v, w, w))
        if mode == BallMode.FLIGHT and v @ n < CONTACT_SPEED:
            # Leaving the table slowly: start the flight just clear of it, so that its
            # table witness starts positive and catches the next contact.
            gap = float(np.linalg.norm(p - contact.point)) - self._radius
            if gap < _LIFT_GAP:
                p = contact.point + (self._radius + _LIFT_GAP) * n
        x_after = np.concatenate([p, v, w])
        return x_after, BallLog(mode, slip_direction, tuple(events))

    def _roll(self, n, v, w):
        """The frictional impulse that stops the contact point slipping (the table map
        with α = 2/5, whose slip after the impulse is zero)."""
        R_WC = physics.frame_from_normal(n)
        A_v, B_v, A_w, B_w = physics.contact_matrices(physics.ROLLING_ALPHA, 0.0, self._params.ball)
        v_c, w_c = R_WC.T @ v, R_WC.T @ w
        return R_WC @ (A_v @ v_c + B_v @ w_c), R_WC @ (A_w @ v_c + B_w @ w_c)

    @staticmethod
    def _at_rest(n, v) -> bool:
        return bool(n[2] > 1.0 - 1e-9 and np.linalg.norm(v) < REST_SPEED)

    # -- guards -----------------------------------------------------------------------

    @staticmethod
    def _state(context) -> np.ndarray:
        return context.get_continuous_state_vector().CopyToVector()

    def _TableGuard(self, context) -> float:
        # Triggers when the ball's surface meets the table top: |p − top| = r.
        return self._table_box.signed_distance(self._state(context)[0:3]) - self._radius

    def _NetGuard(self, context) -> float:
        return self._net_box.signed_distance(self._state(context)[0:3]) - self._radius

    def _FloorGuard(self, context) -> float:
        # Triggers when p_z − r = z_floor.
        return self._state(context)[2] - self._radius - self._params.geometry.floor_height

    def _RacketGuard(self, context) -> float:
        racket = RacketState.from_vector(self._racket_port.Eval(context))
        p = self._state(context)[0:3]
        distance, _, _ = disc_distance(
            p, racket.position, racket.normal, self._params.racket.radius
        )
        return distance - self._radius

    def _LeaveGuard(self, context) -> float:
        log = self.log(context)
        return self._contact_derivative(self._state(context), log.mode, log.slip_direction)[1]

    def _RollingGuard(self, context) -> float:
        x = self._state(context)
        n = self._contact(x[0:3]).normal
        slip = x[3:6] - self._radius * np.cross(x[6:9], n)
        return float(slip @ np.asarray(self.log(context).slip_direction))

    def _RestGuard(self, context) -> float:
        return float(np.linalg.norm(self._state(context)[3:6])) - REST_SPEED

    # -- reset maps ---------------------------------------------------------------------

    def _write(self, state: State, x: np.ndarray, log: BallLog):
        state.get_mutable_continuous_state().SetFromVector(x)
        state.get_mutable_abstract_state(self._log_index).set_value(log)
        if log.events and log.events[-1].kind in END_KINDS:
            return EventStatus.ReachedTermination(self, f"the ball ended by {log.events[-1].kind}")
        return EventStatus.Succeeded()

    def _Initialize(self, context, state: State):
        """A ball that starts touching the table bounces at t = 0 (when it moves into it)
        or starts on it (sliding, rolling or at rest)."""
        x = self._state(context)
        log = self.log(context)
        if self._table_box.signed_distance(x[0:3]) - self._radius > _TOUCHING:
            return EventStatus.DidNothing()
        x_after, log = self._settle(context.get_time(), x, log)
        return self._write(state, x_after, log)

    def _OnTable(self, context, event, state: State):
        x_after, log = self._settle(context.get_time(), self._state(context), self.log(context))
        return self._write(state, x_after, log)

    def _OnRacket(self, context, event, state: State):
        x = self._state(context)
        p, v, w = x[0:3], x[3:6], x[6:9]
        racket = RacketState.from_vector(self._racket_port.Eval(context))
        normal = racket.normal
        _, d_n, rho = disc_distance(p, racket.position, normal, self._params.racket.radius)
        if rho <= self._params.racket.radius:
            detail = "front" if d_n >= 0.0 else "back"
            # The back face is the front face turned half a turn about the racket's x axis.
            flip = np.diag([1.0, -1.0, -1.0]) if d_n < 0.0 else np.eye(3)
            R_WC = racket.rotation @ flip
        else:
            detail = "rim"
            offset = p - racket.position
            in_plane = offset - (offset @ normal) * normal
            rim_point = racket.position + self._params.racket.radius * in_plane / rho
            R_WC = physics.frame_from_normal(p - rim_point)
        contact_point = p - self._radius * R_WC[:, 2]
        v_after, w_after = physics.racket_bounce(
            v, w, R_WC, racket.point_velocity(contact_point), self._params
        )
        log = self.log(context)
        event_ = _event(EventKind.RACKET, context.get_time(), p, v, v_after, w, w_after, detail)
        log = BallLog(BallMode.FLIGHT, (0.0, 0.0, 0.0), log.events + (event_,))
        x_after = np.concatenate([p, v_after, w_after])
        # A ball struck while on (or against) the table: resolve that contact at once.
        if self._table_box.signed_distance(p) - self._radius <= _TOUCHING:
            x_after, log = self._settle(context.get_time(), x_after, log)
        return self._write(state, x_after, log)

    def _OnLeave(self, context, event, state: State):
        x = self._state(context)
        p, v, w = x[0:3], x[3:6], x[6:9]
        contact = self._contact(p)
        n = contact.normal
        p_after = contact.point + (self._radius + _LIFT_GAP) * n
        v_after = v - min(float(v @ n), 0.0) * n
        on_edge = bool(np.any(np.isclose(contact.point[0:2], self._table_lo[0:2]))) or bool(
            np.any(np.isclose(contact.point[0:2], self._table_hi[0:2]))
        )
        detail = "edge" if on_edge or n[2] <= 1.0 - 1e-9 else "lift"
        log = self.log(context)
        event_ = _event(EventKind.LEAVE, context.get_time(), p, v, v_after, w, w, detail)
        log = BallLog(BallMode.FLIGHT, (0.0, 0.0, 0.0), log.events + (event_,))
        return self._write(state, np.concatenate([p_after, v_after, w]), log)

    def _OnRolling(self, context, event, state: State):
        x = self._state(context)
        p, v, w = x[0:3], x[3:6], x[6:9]
        n = self._contact(p).normal
        v_after, w_after = self._roll(n, v, w)
        log = self.log(context)
        events = [_event(EventKind.ROLL, context.get_time(), p, v, v_after, w, w_after, "rolling")]
        if self._at_rest(n, v_after):
            events.append(
                _event(EventKind.REST, context.get_time(), p, v_after, v_after, w_after, w_after)
            )
        log = BallLog(BallMode.ROLLING, (0.0, 0.0, 0.0), log.events + tuple(events))
        return self._write(state, np.concatenate([p, v_after, w_after]), log)

    def _OnRest(self, context, event, state: State):
        x = self._state(context)
        p, v, w = x[0:3], x[3:6], x[6:9]
        if self._contact(p).normal[2] <= 1.0 - 1e-9:
            return EventStatus.DidNothing()  # slow while pivoting on an edge: it still falls
        log = self.log(context)
        event_ = _event(EventKind.REST, context.get_time(), p, v, v, w, w)
        return self._write(state, x, replace(log, events=log.events + (event_,)))

    def _OnNet(self, context, event, state: State):
        return self._end(context, state, EventKind.NET)

    def _OnFloor(self, context, event, state: State):
        return self._end(context, state, EventKind.FLOOR)

    def _end(self, context, state, kind: EventKind):
        x = self._state(context)
        p, v, w = x[0:3], x[3:6], x[6:9]
        log = self.log(context)
        log = replace(log, events=log.events + (_event(kind, context.get_time(), p, v, v, w, w),))
        return self._write(state, x, log)


def _contact_kernel(x, sliding, slip_direction, constants):
    """The contact dynamics of :meth:`BallSimulator.contact_derivative_reference` on
    plain floats: (ẋ as a tuple of 9, the normal force per unit mass)."""
    lo, hi, r, g, k_d, k_m, mu, rolling_factor, spin_gain, beta = constants
    p, v, w = x[0:3], x[3:6], x[6:9]
    c = [min(max(p[i], lo[i]), hi[i]) for i in range(3)]
    d = [p[i] - c[i] for i in range(3)]
    dist = math.sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2])
    n = [d[i] / dist for i in range(3)] if dist > 0.0 else [0.0, 0.0, 1.0]
    free = [1.0 if lo[i] <= p[i] <= hi[i] else 0.0 for i in range(3)]
    speed = math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
    a_free = [
        -k_d * speed * v[0] + k_m * (w[1] * v[2] - w[2] * v[1]),
        -k_d * speed * v[1] + k_m * (w[2] * v[0] - w[0] * v[2]),
        -g - k_d * speed * v[2] + k_m * (w[0] * v[1] - w[1] * v[0]),
    ]
    v_n = v[0] * n[0] + v[1] * n[1] + v[2] * n[2]
    across = [(v[i] - v_n * n[i]) * (1.0 - free[i]) for i in range(3)]
    n_dot = [a / r for a in across]
    a_n = a_free[0] * n[0] + a_free[1] * n[1] + a_free[2] * n[2]
    across2 = across[0] ** 2 + across[1] ** 2 + across[2] ** 2
    normal_force = -across2 / r - a_n - 2.0 * beta * v_n - beta * beta * (dist - r)
    if sliding:
        s_n = slip_direction[0] * n[0] + slip_direction[1] * n[1] + slip_direction[2] * n[2]
        s = [slip_direction[i] - s_n * n[i] for i in range(3)]
        size = math.sqrt(s[0] ** 2 + s[1] ** 2 + s[2] ** 2)
        scale = -mu * max(normal_force, 0.0) / size if size > 0.0 else 0.0
        f = [scale * s[i] for i in range(3)]
    else:
        need = [
            r * (w[1] * n_dot[2] - w[2] * n_dot[1]) - a_free[0],
            r * (w[2] * n_dot[0] - w[0] * n_dot[2]) - a_free[1],
            r * (w[0] * n_dot[1] - w[1] * n_dot[0]) - a_free[2],
        ]
        need_n = need[0] * n[0] + need[1] * n[1] + need[2] * n[2]
        f = [(need[i] - need_n * n[i]) / rolling_factor for i in range(3)]
    a = [a_free[i] + normal_force * n[i] + f[i] for i in range(3)]
    w_dot = [
        -spin_gain * (n[1] * f[2] - n[2] * f[1]),
        -spin_gain * (n[2] * f[0] - n[0] * f[2]),
        -spin_gain * (n[0] * f[1] - n[1] * f[0]),
    ]
    return (v[0], v[1], v[2], a[0], a[1], a[2], w_dot[0], w_dot[1], w_dot[2]), normal_force


def _event(kind, time, p, v_before, v_after, w_before, w_after, detail="") -> ContactEvent:
    return ContactEvent(
        kind=kind,
        time=float(time),
        position=np.array(p, dtype=float),
        velocity_before=np.array(v_before, dtype=float),
        velocity_after=np.array(v_after, dtype=float),
        spin_before=np.array(w_before, dtype=float),
        spin_after=np.array(w_after, dtype=float),
        detail=detail,
    )


class ConstantVelocityRacket(LeafSystem):
    """A racket that moves at constant velocity without turning (report Fig. 7).

    Output port ``racket_state`` (13): the :class:`RacketState` at time t, with its
    position p_WR(t) = p_WR(0) + v_WR t.
    """

    def __init__(self, racket: RacketState):
        super().__init__()
        self._racket = racket
        self._start = racket.as_vector()
        self.DeclareVectorOutputPort(
            "racket_state",
            BasicVector(RACKET_STATE_SIZE),
            self._CalcRacketState,
            prerequisites_of_calc={self.time_ticket()},
        )

    def _CalcRacketState(self, context, output):
        vector = self._start.copy()
        vector[0:3] += context.get_time() * self._racket.velocity
        output.SetFromVector(vector)


@dataclass(frozen=True)
class BallRun:
    """The outcome of :func:`simulate_ball`.

    ``time`` (N,), ``state`` (N, 9) are samples at the requested rate plus the final
    state; ``events`` every event in order; ``end`` is "net", "floor", "rest" (at rest on
    the table) or "duration".
    """

    time: np.ndarray
    state: np.ndarray
    events: list[ContactEvent]
    end: str
    wall_time_s: float
    steps: int

    @property
    def position(self) -> np.ndarray:
        return self.state[:, 0:3]

    @property
    def velocity(self) -> np.ndarray:
        return self.state[:, 3:6]

    @property
    def spin(self) -> np.ndarray:
        return self.state[:, 6:9]

    def events_of(self, kind: str) -> list[ContactEvent]:
        return [e for e in self.events if e.kind == kind]

    def orientation(self) -> np.ndarray:
        """R_WB at every sample (N, 3, 3), for drawing the spin.

        Spin is constant in flight, so there the orientation is integrated exactly: a
        rotation by ω (t − t_event) after each event, starting from the identity. On the
        table (sliding or rolling) the sample's spin stands for the segment's.
        """
        starts = [0.0] + [e.time for e in self.events]
        rotations = np.empty((len(self.time), 3, 3))
        start_rotation = np.eye(3)
        segment = 0
        for i, t in enumerate(self.time):
            while segment + 1 < len(starts) and t >= starts[segment + 1]:
                # Advance the start rotation to the next event with the spin before it.
                e = self.events[segment]
                start_rotation = _rotation(e.spin_before, e.time - starts[segment]) @ (
                    start_rotation
                )
                segment += 1
            spin = self.state[i, 6:9]
            rotations[i] = _rotation(spin, t - starts[segment]) @ start_rotation
        return rotations


def _rotation(spin: np.ndarray, duration: float) -> np.ndarray:
    """exp([ω]× t) by Rodrigues' formula."""
    angle_vector = np.asarray(spin, dtype=float) * duration
    angle = float(np.linalg.norm(angle_vector))
    if angle < 1e-12:
        return np.eye(3)
    k = angle_vector / angle
    K = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return np.eye(3) + math.sin(angle) * K + (1.0 - math.cos(angle)) * (K @ K)


# Relative accuracy of the error-controlled integrator; witness zeros are isolated to
# 1 % of it in seconds (Drake's Simulator), i.e. 10 ns.
DEFAULT_ACCURACY = 1e-6
# The longest step: 1 ms, or less where the speeds demand it (:func:`resolving_max_step`).
DEFAULT_MAX_STEP = 1e-3


class SimulationError(RuntimeError):
    """The simulation broke one of its own invariants (a bug, never bad input)."""


def resolving_max_step(
    initial_state: np.ndarray, params: Params, racket_speed: float = 0.0
) -> float:
    """The longest integrator step at which no contact can be stepped over.

    A witness is checked at the ends of every step, so a step must not carry the ball
    across the thinnest band in which a guard is negative: 2r for the blade (a disc of no
    thickness), 2r + 4 mm for the net. The relative speed is bounded from the start: drag
    only slows the ball, gravity adds at most sqrt(2 g Δz) down to the floor, and a racket
    moving at u adds at most 2u to the ball (e ≤ 1), so |v_ball − v_racket| ≤
    |v0| + sqrt(2 g Δz) + 3u. Capped at :data:`DEFAULT_MAX_STEP`.
    """
    state = np.asarray(initial_state, dtype=float)
    drop = max(state[2] - params.geometry.floor_height, 0.0)
    bound = (
        float(np.linalg.norm(state[3:6]))
        + math.sqrt(2.0 * params.gravity * drop)
        + 3.0 * racket_speed
    )
    band = 2.0 * params.ball.radius
    return min(DEFAULT_MAX_STEP, 0.9 * band / max(bound, 1e-9))


def check_magnitude(vector, limit: float, quantity: str, unit: str) -> None:
    """Raises ``ValueError`` naming ``quantity`` when |vector| exceeds ``limit``: the one
    range check of speeds and spins, for the library and the CLI alike."""
    size = math.hypot(*np.asarray(vector, dtype=float))
    if not (math.isfinite(size) and size <= limit):
        raise ValueError(f"{quantity} {size:.6g} {unit} is outside the range [0, {limit:g}] {unit}")


def validate_initial_state(state: np.ndarray, params: Params) -> None:
    """Raises ``ValueError`` when the ball would start inside the table, against or inside
    the net, below the floor, or outside the documented speed and spin ranges.

    A ball may start touching the table: moving into it, it bounces at t = 0; otherwise it
    starts on it (sliding, rolling or at rest)."""
    state = np.asarray(state, dtype=float)
    if state.shape != (BALL_STATE_SIZE,) or not np.all(np.isfinite(state)):
        raise ValueError(f"the ball state must be 9 finite numbers, got {state!r}")
    p = state[0:3]
    r = params.ball.radius
    check_magnitude(state[3:6], MAX_BALL_SPEED, "ball speed", "m/s")
    check_magnitude(state[6:9], MAX_SPIN, "spin", "rad/s")
    if table_top_box(params.geometry).signed_distance(p) < r - _TOUCHING:
        raise ValueError(f"position {p.tolist()} puts the ball inside the table (radius {r} m)")
    if net_box(params.geometry).signed_distance(p) <= r:
        raise ValueError(f"position {p.tolist()} puts the ball inside the net (or against it)")
    if p[2] - r < params.geometry.floor_height:
        raise ValueError(f"position {p.tolist()} puts the ball below the floor")


def validate_racket(racket: RacketState) -> None:
    """Raises ``ValueError`` for a racket faster than :data:`MAX_RACKET_SPEED`."""
    check_magnitude(racket.velocity, MAX_RACKET_SPEED, "racket speed", "m/s")


def validate_sampling(duration: float, sample_rate: float) -> None:
    """Raises ``ValueError`` unless duration × sample rate is at most :data:`MAX_SAMPLES`."""
    if not (math.isfinite(duration) and duration > 0.0):
        raise ValueError(f"duration must be a positive number of seconds, got {duration!r}")
    if not (math.isfinite(sample_rate) and sample_rate > 0.0):
        raise ValueError(f"sample_rate must be positive, got {sample_rate!r}")
    if duration * sample_rate > MAX_SAMPLES:
        raise ValueError(
            f"duration x sample rate = {duration:g} s x {sample_rate:g} Hz = "
            f"{duration * sample_rate:.0f} samples is above the limit of {MAX_SAMPLES:,}"
        )


def simulate_ball(
    initial_state: np.ndarray,
    params: Params,
    duration: float,
    racket: RacketState | None = None,
    sample_rate: float = 1000.0,
    accuracy: float = DEFAULT_ACCURACY,
    max_step: float | None = None,
) -> BallRun:
    """Simulates one ball from ``initial_state`` for ``duration`` seconds or until it
    touches the net, reaches the floor or comes to rest on the table.

    ``racket``, when given, moves at its constant velocity (:class:`ConstantVelocityRacket`).
    ``sample_rate`` (Hz) sets the trajectory's sampling; events are exact regardless.
    ``max_step`` defaults to :func:`resolving_max_step`.
    """
    import time as _time

    validate_initial_state(initial_state, params)
    validate_sampling(duration, sample_rate)
    racket_speed = 0.0
    if racket is not None:
        validate_racket(racket)
        racket_speed = float(np.linalg.norm(racket.velocity))
    if max_step is None:
        max_step = resolving_max_step(initial_state, params, racket_speed)

    builder = DiagramBuilder()
    ball = builder.AddSystem(BallSimulator(params))
    ball.set_name("ball")
    if racket is not None:
        source = builder.AddSystem(ConstantVelocityRacket(racket))
        builder.Connect(source.get_output_port(), ball.get_racket_input_port())
    logger = LogVectorOutput(ball.get_output_port(), builder, publish_period=1.0 / sample_rate)
    diagram = builder.Build()

    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    ball.set_ball_state(ball.GetMyMutableContextFromRoot(context), initial_state)
    context.SetAccuracy(accuracy)
    simulator.get_mutable_integrator().set_maximum_step_size(max_step)
    started = _time.perf_counter()
    simulator.Initialize()
    status = simulator.AdvanceTo(duration)
    wall = _time.perf_counter() - started

    return collect_ball_run(simulator, ball, logger, status, wall)


def collect_ball_run(
    simulator: Simulator, ball: BallSimulator, logger, status, wall_time_s: float
) -> BallRun:
    """The :class:`BallRun` of a finished simulation of a diagram containing ``ball``:
    the logged samples plus the final state, the events, and why the run ended.

    Raises :class:`SimulationError` if any sample has the ball inside the table: the
    simulator must never lose the ball through it."""
    context = simulator.get_context()
    log = logger.FindLog(context)
    times = log.sample_times()
    states = log.data().T
    final_time = context.get_time()
    ball_context = ball.GetMyContextFromRoot(context)
    final_state = ball_context.get_continuous_state_vector().CopyToVector()
    if len(times) == 0 or times[-1] < final_time:
        times = np.append(times, final_time)
        states = np.vstack([states, final_state])
    events = ball.events(ball_context)
    end = "duration"
    if status.reason() == status.ReturnReason.kReachedTerminationCondition:
        end = events[-1].kind.value
    params = ball.params
    box, r = table_top_box(params.geometry), params.ball.radius
    depths = r - box.signed_distances(np.asarray(states)[:, 0:3])
    if len(depths) and depths.max() > 1e-6:
        i = int(np.argmax(depths))
        raise SimulationError(
            f"the ball is {depths[i] * 1e3:.3f} mm inside the table at t = {times[i]:.6f} s "
            f"(position {np.round(states[i][0:3], 6).tolist()})"
        )
    return BallRun(
        time=np.asarray(times),
        state=np.asarray(states),
        events=events,
        end=end,
        wall_time_s=wall_time_s,
        steps=simulator.get_num_steps_taken(),
    )
