"""The ball as a Drake ``LeafSystem``: flight as continuous state, a witness function for
every contact, and unrestricted-update events that apply the reset maps of
:mod:`drake_tt.sim.contact` and :func:`drake_tt.core.physics.racket_bounce`."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import (
    BasicVector,
    Context,
    EventStatus,
    LeafSystem,
    State,
    UnrestrictedUpdateEvent,
    WitnessFunctionDirection,
)

from drake_tt.core import physics
from drake_tt.core.geometry import disc_distance, net_box
from drake_tt.core.params import Params
from drake_tt.sim.contact import LIFT_GAP, REST_SPEED, TOUCHING, TableContact
from drake_tt.sim.events import (
    BALL_STATE_SIZE,
    END_KINDS,
    BallLog,
    BallMode,
    ContactEvent,
    EventKind,
    SimulationError,
    contact_event,
)
from drake_tt.sim.racket import RACKET_STATE_SIZE, RacketState
from drake_tt.sim.reality import Reality

# How near (m, beyond the ball's radius) the ball must be to a racket's zone for its guard
# to be evaluated: far more than a step carries the ball (resolving_max_step keeps that
# under 2r), so the guard is always positive when it starts being evaluated.
ZONE_MARGIN = 0.1


class BallSimulator(LeafSystem):
    """Flight and contacts of one table-tennis ball.

    Continuous state (9): [p_WB (3, m), v_WB (3, m/s), ω_WB (3, rad/s)] in the world frame.
    Abstract state: a :class:`BallLog` (mode and events), read with :meth:`log`.

    Input port ``racket_state`` (13, optional — leave unconnected for no racket): the racket
    frame's pose and velocity, laid out as in :class:`RacketState`. With ``rackets`` > 1
    (two robots at one table) the further rackets come in on ``racket_state_1``, ... and
    every racket event names its racket (:attr:`ContactEvent.racket`: the port's index).

    Output port ``ball_state`` (9): the continuous state.

    Witness functions (all trigger when their guard goes from positive to non-positive):
      - table (flight): distance from the ball centre to the table top minus r. Over the
        surface this is p_z − r; at an edge or underneath it is the distance to the
        nearest point, so the bounce is about that point's normal. A bounce that leaves
        the ball slower than :data:`~drake_tt.sim.contact.CONTACT_SPEED` off the table
        puts it in contact.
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

    def __init__(
        self,
        params: Params,
        step_bound: float | None = 1e-3,
        reality: Reality | None = None,
        rackets: int = 1,
        racket_zones: tuple | None = None,
    ):
        """``step_bound`` (s): a no-op periodic event at this period keeps every
        integrator step this short even in a Simulator whose maximum step was left at
        its default, so that no contact is stepped over at speeds up to ~40 m/s (see
        :func:`~drake_tt.sim.runs.resolving_max_step` for faster rackets). ``None``
        leaves the step to the integrator's settings. ``reality``: the measured errors
        of the racket and table maps, drawn at every hit and bounce (None: the model's
        maps exactly). ``rackets``: how many racket inputs (1 or 2). ``racket_zones``:
        for each racket, an x interval (m) its blade can never leave, or None; its guard
        is then evaluated only while the ball is within :data:`ZONE_MARGIN` of it (a
        rally: the far robot's racket is not looked at while the ball is at our end)."""
        super().__init__()
        if rackets not in (1, 2):
            raise ValueError(f"rackets must be 1 or 2, got {rackets}")
        self._reality = reality
        if step_bound is not None:
            self.DeclarePeriodicPublishEvent(step_bound, 0.0, self._StepBound)
        self._params = params
        self._table = TableContact(params)
        self._table_lo, self._table_hi = self._table.bounds
        self._net_box = net_box(params.geometry)
        self._radius = params.ball.radius
        self.DeclareContinuousState(BALL_STATE_SIZE)
        self._log_index = self.DeclareAbstractState(AbstractValue.Make(BallLog()))
        names = ["racket_state"] + [f"racket_state_{i}" for i in range(1, rackets)]
        self._racket_ports = [self.DeclareVectorInputPort(n, RACKET_STATE_SIZE) for n in names]
        self._label_rackets = rackets > 1
        zones = racket_zones or (None,) * rackets
        if len(zones) != rackets:
            raise ValueError(f"racket_zones: one per racket ({rackets}), got {len(zones)}")
        margin = params.ball.radius + ZONE_MARGIN
        self._zones = [
            (-math.inf, math.inf) if z is None else (float(z[0]) - margin, float(z[1]) + margin)
            for z in zones
        ]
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
            BallMode.ENDED: [],
        }
        self._racket_witnesses = [
            witness(
                "racket" if i == 0 else f"racket_{i}",
                lambda context, i=i: self._RacketGuard(context, i),
                lambda context, event, state, i=i: self._OnRacket(context, event, state, i),
            )
            for i in range(rackets)
        ]

    @property
    def params(self) -> Params:
        return self._params

    def _StepBound(self, context):
        return EventStatus.DidNothing()

    def get_racket_input_port(self, index: int = 0):
        return self._racket_ports[index]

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
        if mode == BallMode.ENDED:
            xdot = np.zeros(BALL_STATE_SIZE)
        elif mode == BallMode.FLIGHT:
            xdot = physics.ball_state_derivative(x, self._params)
        else:
            log = context.get_abstract_state(self._log_index).get_value()
            xdot = self._contact_derivative(x, mode, log.slip_direction)[0]
        derivatives.get_mutable_vector().SetFromVector(xdot)

    def _CalcBallState(self, context, output):
        output.SetFromVector(context.get_continuous_state_vector().CopyToVector())

    def _contact_derivative(
        self, x: np.ndarray, mode: BallMode, slip_direction=(0.0, 0.0, 0.0)
    ) -> tuple[np.ndarray, float]:
        return self._table.derivative(x, mode, slip_direction)

    def contact_derivative_reference(
        self, x: np.ndarray, mode: BallMode, slip_direction=(0.0, 0.0, 0.0)
    ) -> tuple[np.ndarray, float]:
        """ẋ of a ball held on the table and its normal force per unit mass: see
        :meth:`drake_tt.sim.contact.TableContact.derivative_reference`."""
        return self._table.derivative_reference(x, mode, slip_direction)

    def DoGetWitnessFunctions(self, context):
        mode = self._mode(context)
        witnesses = self._witnesses[mode]
        if mode == BallMode.ENDED:
            return witnesses
        x = context.get_continuous_state_vector()[0]
        return witnesses + [
            w
            for w, port, (lo, hi) in zip(
                self._racket_witnesses, self._racket_ports, self._zones, strict=True
            )
            if lo <= x <= hi and port.HasValue(context)
        ]

    # -- guards -----------------------------------------------------------------------

    @staticmethod
    def _state(context) -> np.ndarray:
        return context.get_continuous_state_vector().CopyToVector()

    def _TableGuard(self, context) -> float:
        # Triggers when the ball's surface meets the table top: |p − top| = r.
        return self._table.gap(self._state(context)[0:3])

    def _NetGuard(self, context) -> float:
        return self._net_box.signed_distance(self._state(context)[0:3]) - self._radius

    def _FloorGuard(self, context) -> float:
        # Triggers when p_z − r = z_floor.
        return self._state(context)[2] - self._radius - self._params.geometry.floor_height

    def _RacketGuard(self, context, index: int = 0) -> float:
        centre, normal = RacketState.face_of(self._racket_ports[index].Eval(context))
        distance, _, _ = disc_distance(
            self._state(context)[0:3], centre, normal, self._params.racket.radius
        )
        return distance - self._radius

    def _LeaveGuard(self, context) -> float:
        log = self.log(context)
        return self._contact_derivative(self._state(context), log.mode, log.slip_direction)[1]

    def _RollingGuard(self, context) -> float:
        x = self._state(context)
        n = self._table.contact(x[0:3]).normal
        slip = x[3:6] - self._radius * np.cross(x[6:9], n)
        return float(slip @ np.asarray(self.log(context).slip_direction))

    def _RestGuard(self, context) -> float:
        return float(np.linalg.norm(self._state(context)[3:6])) - REST_SPEED

    # -- reset maps ---------------------------------------------------------------------

    def _write(self, state: State, x: np.ndarray, log: BallLog):
        ended = bool(log.events) and log.events[-1].kind in END_KINDS
        if ended:
            # The run is over: the ball keeps this state even if the simulation goes on.
            log = replace(log, mode=BallMode.ENDED)
        state.get_mutable_continuous_state().SetFromVector(x)
        state.get_mutable_abstract_state(self._log_index).set_value(log)
        if ended:
            return EventStatus.ReachedTermination(self, f"the ball ended by {log.events[-1].kind}")
        return EventStatus.Succeeded()

    def _Initialize(self, context, state: State):
        """Contacts at t = 0 are resolved as they would be during the run: a ball touching
        the blade and moving into it is struck at once; a ball touching the table bounces
        (when it moves into it) or starts on it (sliding, rolling or at rest); a ball
        touching the floor and not rising from it has reached the floor, which ends the
        run. A ball that starts inside the blade cannot be resolved and is an error
        (:func:`drake_tt.sim.validation.validate_racket_start` refuses it first)."""
        time = context.get_time()
        x = self._state(context)
        log = self.log(context)
        changed = False
        for index, port in enumerate(self._racket_ports):
            if changed or not port.HasValue(context):
                continue
            racket = RacketState.from_vector(port.Eval(context))
            gap = self._blade_gap(x[0:3], racket)
            if gap < -TOUCHING:
                raise SimulationError(
                    f"the ball starts {(self._radius + gap) * 1e3:.1f} mm from the blade, inside it"
                )
            if gap <= TOUCHING:
                hit = self._racket_reset(time, x, log, racket, True, index)
                if hit is not None:
                    (x, log), changed = hit, True
        if not changed and self._table.gap(x[0:3]) <= TOUCHING:
            (x, log), changed = self._settle(time, x, log), True
        floor_gap = x[2] - self._radius - self._params.geometry.floor_height
        if log.mode == BallMode.FLIGHT and floor_gap <= TOUCHING and x[5] <= 0.0:
            p, v, w = x[0:3], x[3:6], x[6:9]
            event_ = contact_event(EventKind.FLOOR, time, p, v, v, w, w)
            log, changed = replace(log, events=log.events + (event_,)), True
        if not changed:
            return EventStatus.DidNothing()
        return self._write(state, x, log)

    def _OnTable(self, context, event, state: State):
        x_after, log = self._settle(context.get_time(), self._state(context), self.log(context))
        return self._write(state, x_after, log)

    def _settle(self, time: float, x: np.ndarray, log: BallLog) -> tuple[np.ndarray, BallLog]:
        """The table contact resolved, its bounce drawn from the reality when there is one."""
        bounce = None
        if self._reality is not None:
            bounce = self._reality.table_params(self._params, len(log.events))
        return self._table.settle(time, x, log, bounce)

    def _blade_gap(self, p: np.ndarray, racket: RacketState) -> float:
        """Distance from the ball's surface to the blade disc (negative: overlapping)."""
        distance, _, _ = disc_distance(
            p, racket.position, racket.normal, self._params.racket.radius
        )
        return distance - self._radius

    def _racket_reset(
        self,
        time: float,
        x: np.ndarray,
        log: BallLog,
        racket: RacketState,
        only_approaching,
        index: int = 0,
    ) -> tuple[np.ndarray, BallLog] | None:
        """The state and log after the blade of racket ``index`` strikes the ball at
        ``time``; ``None`` when ``only_approaching`` and the ball is not moving into it."""
        p, v, w = x[0:3], x[3:6], x[6:9]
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
        u = racket.point_velocity(contact_point)
        if only_approaching and (v - u) @ R_WC[:, 2] >= 0.0:
            return None
        v_after, w_after = physics.racket_bounce(v, w, R_WC, u, self._params)
        if self._reality is not None:
            residual = self._reality.racket_residual(len(log.events))
            if residual is not None:
                change = physics.residual_change(physics.hit_frame(v - u, R_WC[:, 2])) @ residual
                v_after, w_after = v_after + change[3:6], w_after + change[6:9]
        event_ = contact_event(EventKind.RACKET, time, p, v, v_after, w, w_after, detail)
        if self._label_rackets:
            event_ = replace(event_, racket=index)
        log = BallLog(BallMode.FLIGHT, (0.0, 0.0, 0.0), log.events + (event_,))
        x_after = np.concatenate([p, v_after, w_after])
        # A ball struck while on (or against) the table: resolve that contact at once.
        if self._table.gap(p) <= TOUCHING:
            x_after, log = self._settle(time, x_after, log)
        return x_after, log

    def _OnRacket(self, context, event, state: State, index: int = 0):
        racket = RacketState.from_vector(self._racket_ports[index].Eval(context))
        x_after, log = self._racket_reset(
            context.get_time(), self._state(context), self.log(context), racket, False, index
        )
        return self._write(state, x_after, log)

    def _OnLeave(self, context, event, state: State):
        x = self._state(context)
        p, v, w = x[0:3], x[3:6], x[6:9]
        contact = self._table.contact(p)
        n = contact.normal
        p_after = contact.point + (self._radius + LIFT_GAP) * n
        v_after = v - min(float(v @ n), 0.0) * n
        on_edge = bool(np.any(np.isclose(contact.point[0:2], self._table_lo[0:2]))) or bool(
            np.any(np.isclose(contact.point[0:2], self._table_hi[0:2]))
        )
        detail = "edge" if on_edge or n[2] <= 1.0 - 1e-9 else "lift"
        log = self.log(context)
        event_ = contact_event(EventKind.LEAVE, context.get_time(), p, v, v_after, w, w, detail)
        log = BallLog(BallMode.FLIGHT, (0.0, 0.0, 0.0), log.events + (event_,))
        return self._write(state, np.concatenate([p_after, v_after, w]), log)

    def _OnRolling(self, context, event, state: State):
        x = self._state(context)
        p, v, w = x[0:3], x[3:6], x[6:9]
        n = self._table.contact(p).normal
        v_after, w_after = self._table.roll(n, v, w)
        log = self.log(context)
        events = [
            contact_event(EventKind.ROLL, context.get_time(), p, v, v_after, w, w_after, "rolling")
        ]
        if self._table.at_rest(n, v_after):
            events.append(
                contact_event(
                    EventKind.REST, context.get_time(), p, v_after, v_after, w_after, w_after
                )
            )
        log = BallLog(BallMode.ROLLING, (0.0, 0.0, 0.0), log.events + tuple(events))
        return self._write(state, np.concatenate([p, v_after, w_after]), log)

    def _OnRest(self, context, event, state: State):
        x = self._state(context)
        p, v, w = x[0:3], x[3:6], x[6:9]
        if self._table.contact(p).normal[2] <= 1.0 - 1e-9:
            return EventStatus.DidNothing()  # slow while pivoting on an edge: it still falls
        log = self.log(context)
        event_ = contact_event(EventKind.REST, context.get_time(), p, v, v, w, w)
        return self._write(state, x, replace(log, events=log.events + (event_,)))

    def _OnNet(self, context, event, state: State):
        return self._end(context, state, EventKind.NET)

    def _OnFloor(self, context, event, state: State):
        return self._end(context, state, EventKind.FLOOR)

    def _end(self, context, state, kind: EventKind):
        x = self._state(context)
        p, v, w = x[0:3], x[3:6], x[6:9]
        log = self.log(context)
        log = replace(
            log, events=log.events + (contact_event(kind, context.get_time(), p, v, v, w, w),)
        )
        return self._write(state, x, log)
