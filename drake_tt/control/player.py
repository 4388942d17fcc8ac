"""The player loop: the robot sees the ball only through a noisy camera, estimates its
state and spin, and re-plans its stroke while the arm moves — one Drake Diagram.

    ball (BallSimulator) ─ball_state→ camera (BallCamera) ─detection→ estimator (BallEstimator)
        ↑ racket_state                                                     │ estimate
    adapter ← plant (MultibodyPlant) ─state→ planner (BallPlanner) ←───────┘
                   ↑ actuation          │ desired_state, desired_acceleration
            saturation ← controller (InverseDynamicsController)

:func:`build_player` builds it with named ports; :func:`play` runs and judges one ball.
The planner re-plans the ball program (warm-started from its previous plan) and the arm's
stroke (from the reference's state at that instant, so the stroke changes without a jump)
at ``replan_rate_hz`` once the estimate is confident, and stops re-planning ``freeze_s``
before the planned hit (docs/design.md, "The player loop").

Thinking is not free: a plan computed from the estimate read at ``t`` takes effect at
``t + Δ`` (Δ: its measured time, the stroke planned from a commit time with a margin, or
the fixed budget ``PlayerConfig.compute_s``, which covers the whole re-plan). Until then
the arm follows its previous stroke, and the new stroke starts from that stroke's q, q̇,
q̈ at ``t + Δ``; a plan that would take effect inside its own freeze window or after the
hit of the stroke being played is dropped. The stroke's independent check runs beside
the critical path (docs/player.md, "Thinking takes time").
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import BasicVector, Diagram, DiagramBuilder, LeafSystem
from pydrake.systems.primitives import LogVectorOutput

from drake_tt.control.closed_loop import (
    LiveView,
    add_arm_controller,
    add_ball_on_racket,
    add_live_view,
)
from drake_tt.core.params import Params
from drake_tt.perception.camera import BallCamera, CameraConfig
from drake_tt.perception.estimator import BallEstimator, FilterConfig
from drake_tt.planning.arm_program import SOLVED as ARM_SOLVED
from drake_tt.planning.arm_program import (
    ArmOptions,
    ArmPlan,
    ArmStart,
    ArmStatus,
    StrokePlan,
    finish_plan,
    plan_arm,
    plan_stroke,
)
from drake_tt.planning.arm_stroke import warm_clarabel
from drake_tt.planning.ball_program import (
    TAU,
    BallPlan,
    BallRequest,
    PlannerOptions,
    plan_ball,
)
from drake_tt.planning.robust_types import RobustOptions
from drake_tt.planning.target_types import GRID_T, GRID_X, GRID_Y, PLAYER_GRID, TargetChoice
from drake_tt.planning.verification import landing_after_hit
from drake_tt.robot.cell import RobotCell, load_cell
from drake_tt.robot.scene import ArmKinematics, Scene, add_scene
from drake_tt.sim.reality import Reality
from drake_tt.sim.simulator import (
    DEFAULT_ACCURACY,
    BallRun,
    BallSimulator,
    ContactEvent,
    EventKind,
    collect_ball_run,
    resolving_max_step,
)

# The nominal ball the planner is warmed up with before play (the report's topspin rally
# ball): any ball the planner returns would do; it only has to exercise every program.
WARM_UP_BALL = np.array([1.2, 0.1, 0.3, -4.5, 0.0, 1.5, 0.0, -60.0, 0.0])
# The nominal plans of the (cell, params, options) planners this process was warmed for.
_WARMED: dict = {}

# How long play() runs: until the return's planned landing plus LANDING_MARGIN_S (the
# judge needs the first table contact after the hit, which a plan off by a few ms still
# reaches well inside it), or until the ball's run ends (floor, net, rest); before any
# plan, and at the most, MAX_RUN_S (an incoming ball reaching the arm within 10 s, then a
# return of the longest allowed flight time, 5 s).
LANDING_MARGIN_S = 0.5
MAX_RUN_S = 15.0
RUN_CHUNK_S = 0.05  # simulated time between checks of the deadline (and progress reports)
MAX_COMPUTE_S = 1.0  # the largest fixed compute budget accepted
# Measured compute: a stroke is planned to start at a commit time, the wall time spent so
# far plus ARM_TIME_MARGIN times the previous arm program's wall time (at least
# MIN_ARM_TIME_S); an arm program that ends after its commit time is run again with twice
# the margin's time, at most ARM_ATTEMPTS times in all, and the plan is dropped if still
# late.
ARM_TIME_MARGIN = 1.5
MIN_ARM_TIME_S = 0.003
ARM_ATTEMPTS = 3
# Measured compute: no smaller hitting volume is tried once a re-plan has spent this long
# (each costs a cold ball solve; a plan that late is mostly dropped anyway).
MAX_REPLAN_S = 0.03


class PlayerConfigError(ValueError):
    """A player setting outside its range. ``parameter`` names the
    :class:`PlayerConfig` field; ``value``, ``low``, ``high`` are in its units."""

    def __init__(self, parameter: str, value: float, low: float, high: float, unit: str):
        super().__init__(f"{parameter} {value:g} is outside [{low:g}, {high:g}] {unit}")
        self.parameter, self.value, self.low, self.high, self.unit = (
            parameter, value, low, high, unit,
        )  # fmt: skip


@dataclass(frozen=True)
class PlayerConfig:
    replan_rate_hz: float = 50.0
    freeze_s: float = 0.1  # no new stroke this close before the planned hit
    min_detections: int = 10  # the estimate's detections before the first plan
    max_position_std_m: float = 0.01  # the estimate's position σ before the first plan
    replan: bool = True  # False: plan once, from the first confident estimate
    # The compute time a plan is charged before it takes effect: None, its measured wall
    # time; a number (s), that fixed budget (reproducible runs; 0 makes thinking free).
    compute_s: float | None = None

    def __post_init__(self):
        if not (1.0 <= self.replan_rate_hz <= 500.0):
            raise PlayerConfigError("replan_rate_hz", self.replan_rate_hz, 1.0, 500.0, "Hz")
        if self.compute_s is not None and not (
            isinstance(self.compute_s, (int, float))
            and math.isfinite(self.compute_s)
            and 0.0 <= self.compute_s <= MAX_COMPUTE_S
        ):
            raise PlayerConfigError("compute_s", self.compute_s, 0.0, MAX_COMPUTE_S, "s")


@dataclass
class Replan:
    time: float  # s, on the ball's clock
    solve_time_s: float  # ball and arm programs
    status: str  # the ball plan's status, or why no stroke was handed over
    hit_time: float | None = None  # of the stroke handed over (None: none was)
    landing: np.ndarray | None = None  # the plan's landing point
    hit_point: np.ndarray | None = None  # the ball's centre at the planned hit
    estimate_time: float | None = None  # s: the time of the estimate planned from
    bounced: bool = False  # the estimate had seen the bounce
    applied_at: float | None = None  # s: when the stroke took effect (None: none did)
    compute_s: float | None = None  # s: the compute time charged (applied_at - time)
    overran: bool = False  # fixed budget: the critical path's wall time exceeded it
    dropped: bool = False  # a stroke was planned but would have taken effect too late
    critical_s: float | None = None  # s: ball program and stroke (what the stroke waits for)
    check_s: float | None = None  # s: the stroke's independent check and samples, beside it
    check_ok: bool | None = None  # the check's verdict (None: no stroke reached it)
    ball_path: str = ""  # how the ball program was solved (its plan's solver path)
    probability_legal: float | None = None  # a robust plan's predicted P(legal return)
    arm_method: str = ""  # the program that made the stroke
    trajectory: object | None = field(default=None, repr=False)  # the stroke handed over

    @property
    def handed_over(self) -> bool:
        """A new stroke replaced the one being played, at ``applied_at``."""
        return self.hit_time is not None


@dataclass
class _Pending:
    """A stroke computed and waiting for the time it takes effect."""

    trajectory: object
    arm_plan: ArmPlan
    ball_plan: BallPlan
    hit_time: float
    applied_at: float


@dataclass
class _PlannerState:
    trajectory: object | None = None  # the stroke being played (a Drake trajectory)
    ball_plan: BallPlan | None = None
    arm_plan: ArmPlan | None = None
    hit_time: float | None = None
    replans: list = field(default_factory=list)
    pending: _Pending | None = None  # a stroke in flight (computed, not yet in effect)
    arm_time_s: float = MIN_ARM_TIME_S  # the last stroke's critical wall time
    busy_until: float = -math.inf  # s: the check of the last plan ends (no plan starts before)
    chosen: tuple | None = None  # (target, flight time) the planner chose (no target given)
    choice: TargetChoice | None = None  # how it chose them
    rejected: bool = False  # the stroke in effect failed its check: re-plan at once
    # A rally's planner (drake_tt.control.match): the ball it follows (the estimator's
    # track, 0 before the first), since when, and each earlier ball's (track, start, state).
    track: int = 0
    track_started: float = 0.0
    shots: tuple = ()

    def __deepcopy__(self, memo) -> _PlannerState:
        # Drake copies abstract state on every update; nothing in it is changed in place
        # once stored (an update builds a new state with a new list), so a shallow copy is
        # a true copy. A deep one cost 0.5 s of a 4 s play (the list of re-plans grows).
        return replace(self, replans=list(self.replans))


class BallPlanner(LeafSystem):
    """Inputs ``estimate`` (the estimator's) and ``arm_state`` ([q, v]); outputs
    ``desired_state`` ([q, v] of the current stroke, home at rest before the first) and
    ``desired_acceleration``. Re-plans at ``replan_rate_hz``."""

    def __init__(
        self,
        params: Params,
        kinematics: ArmKinematics,
        target: np.ndarray | None,
        flight_time: float | None,
        config: PlayerConfig = PlayerConfig(),
        options: PlannerOptions | None = None,
        arm_options: ArmOptions | None = None,
    ):
        super().__init__()
        self.params, self.kinematics, self.config = params, kinematics, config
        # None: the planner chooses them at its first plan (drake_tt.planning.target) and
        # re-plans to that choice.
        self.target = None if target is None else np.asarray(target, dtype=float)
        self.flight_time = None if flight_time is None else float(flight_time)
        self.options = player_options(options or PlannerOptions.for_cell(kinematics.cell), target)
        self.arm_options = arm_options or ArmOptions()
        n = kinematics.num_joints
        self._estimate = self.DeclareVectorInputPort("estimate", 21)
        # The estimate's covariance (81, row by row): a robust plan carries it to its hit.
        self._covariance = self.DeclareVectorInputPort("covariance", 81)
        self.DeclareVectorInputPort("arm_state", 2 * n)
        self._state = self.DeclareAbstractState(AbstractValue.Make(_PlannerState()))
        self._nominal: tuple = (None, None)  # warm_up's plans (ball, arm): first warm start
        self._memo: tuple | None = None  # the last (trajectory, t, reference)
        period = 1.0 / config.replan_rate_hz
        self.DeclarePeriodicUnrestrictedUpdateEvent(period, 2e-4, self._Update)
        deps = {self.all_state_ticket(), self.time_ticket()}
        self.DeclareVectorOutputPort("desired_state", BasicVector(2 * n), self._Desired, deps)
        self.DeclareVectorOutputPort(
            "desired_acceleration", BasicVector(n), self._Acceleration, deps
        )

    def warm_up(self) -> None:
        """Plans one nominal ball and its stroke before the ball is in play, as a real
        system does before a rally: the compiled kernels load, the programs and the plants
        are built, so that the first plan in play costs what a re-plan costs. Nothing of
        it is kept but the nominal plan, which starts the first plan of a ball (it sees
        nothing of the ball to be played: a warm start only). Once per process for a
        cell, parameters, target and program settings: a later player finds them warm."""
        key = (
            self.kinematics.cell.label, self.params, self.options, self.arm_options,
            None if self.target is None else tuple(self.target), self.flight_time,
        )  # fmt: skip
        if key not in _WARMED:
            warm_clarabel()  # the stroke's fallback solver: its first solve costs ~125 ms
            request = BallRequest(WARM_UP_BALL, self.target, self.flight_time)
            ball = plan_ball(request, self.params, options=self.options)
            arm = None
            if ball.hit is not None:
                arm = plan_arm(
                    ball.hit, self.kinematics, options=self.arm_options, params=self.params
                )
            _WARMED[key] = (ball if ball.hit is not None else None, arm)
        self._nominal = _WARMED[key]

    def _reference(self, trajectory, t: float):
        """q, q̇, q̈ of the stroke at t (held at its ends; home at rest before any). The
        last answer is kept: the desired state and acceleration ports ask for the same
        (trajectory, t) in turn at every derivative evaluation."""
        memo = self._memo
        if memo is not None and memo[0] is trajectory and memo[1] == t:
            return memo[2]
        value = self._reference_at(trajectory, t)
        self._memo = (trajectory, t, value)
        return value

    def _reference_at(self, trajectory, t: float):
        n = self.kinematics.num_joints
        if trajectory is None:
            return self.kinematics.home.copy(), np.zeros(n), np.zeros(n)
        inside = trajectory.start_time() <= t < trajectory.end_time()
        t = min(max(t, trajectory.start_time()), trajectory.end_time())
        q = trajectory.value(t)[:, 0]
        if not inside:
            return q, np.zeros(n), np.zeros(n)
        return (
            q,
            trajectory.EvalDerivative(t, 1)[:, 0],
            trajectory.EvalDerivative(t, 2)[:, 0],
        )

    @staticmethod
    def _in_effect(s: _PlannerState, t: float) -> _PlannerState:
        """The planner's state as it acts at t: a pending stroke whose time has come
        replaces the one being played."""
        p = s.pending
        if p is None or t < p.applied_at:
            return s
        return replace(
            s, trajectory=p.trajectory, arm_plan=p.arm_plan, ball_plan=p.ball_plan,
            hit_time=p.hit_time, pending=None,
        )  # fmt: skip

    def _trajectory(self, context):
        s, t = context.get_abstract_state(self._state).get_value(), context.get_time()
        p = s.pending
        return p.trajectory if p is not None and t >= p.applied_at else s.trajectory

    def _Desired(self, context, output):
        q, v, _ = self._reference(self._trajectory(context), context.get_time())
        output.SetFromVector(np.concatenate([q, v]))

    def _Acceleration(self, context, output):
        output.SetFromVector(self._reference(self._trajectory(context), context.get_time())[2])

    def _stored(self, context) -> _PlannerState:
        """The planner's state as the update starts from it (a subclass may start a new
        ball here: :class:`drake_tt.control.match.RallyPlanner`)."""
        return context.get_abstract_state(self._state).get_value()

    def _Update(self, context, state):
        raw = context.get_abstract_state(self._state).get_value()
        t = context.get_time()
        old = self._in_effect(self._stored(context), t)
        if old is not raw:  # the stroke in flight took effect since the last update
            state.get_mutable_abstract_state(self._state).set_value(old)
        if old.pending is not None or t < old.busy_until:  # a plan or its check in flight
            return
        estimate = np.asarray(self._estimate.Eval(context))
        c = self.config
        ready = estimate[20] >= c.min_detections and np.max(estimate[10:13]) <= c.max_position_std_m
        if not ready or (old.trajectory is not None and not c.replan and not old.rejected):
            return
        if old.hit_time is not None and t > old.hit_time - c.freeze_s and not old.rejected:
            return  # frozen (unless the stroke in effect failed its check: replace it)
        covariance = None
        if self._covariance.HasValue(context):  # a nominal plan carries it (for assess_plan)
            P = np.asarray(self._covariance.Eval(context)).reshape(9, 9)
            P = 0.5 * (P + P.T)
            values, vectors = np.linalg.eigh(P)  # a filter's round-off never loses a plan
            covariance = (vectors * np.maximum(values, 0.0)) @ vectors.T
        new = replace(old, replans=list(old.replans), rejected=False)
        new.replans.append(self._replan(t, estimate, old, new, covariance))
        state.get_mutable_abstract_state(self._state).set_value(new)

    def _replan(
        self,
        t: float,
        estimate: np.ndarray,
        old: _PlannerState,
        new: _PlannerState,
        covariance: np.ndarray | None = None,
    ):
        """One re-plan from the estimate read at t (and its ``covariance``, which a robust
        plan carries to its hit): the ball program and the stroke (the critical path: what
        the stroke waits for), then the stroke's independent check and samples (beside
        it, on a second worker). Updates ``new`` (the pending stroke, the lane's busy
        time, the arm's time) and returns the record."""
        c = self.config
        started = time.perf_counter()
        t_est, mean, bounced = float(estimate[0]), estimate[1:10], bool(estimate[19] > 0.5)
        try:
            target, flight_time = self.target, self.flight_time
            if target is None and old.chosen is not None:
                target, flight_time = old.chosen
            request = BallRequest(mean, target, flight_time, bounced=bounced, covariance=covariance)
        except ValueError as err:
            return Replan(t, time.perf_counter() - started, f"bad estimate: {err}")
        # The first plan of a ball starts from the warm-up's nominal plans (ball and
        # stroke); a first stroke the fast paths cannot make is planned again cold
        # (inverse kinematics from home, the joint program as fallback), charged too.
        nominal_ball, nominal_arm = self._nominal
        previous_ball = nominal_ball if old.ball_plan is None else old.ball_plan
        warm = None
        if previous_ball is not None and previous_ball.request.bounced == bounced:
            warm = previous_ball
        elif (
            previous_ball is not None
            and bounced
            and previous_ball.decision is not None
            and old.hit_time is not None
        ):
            # Across the bounce the hit time's origin moves from the bounce to the
            # estimate: the stroke's absolute hit time carries over (else a cold solve,
            # the slowest re-plan of a ball).
            decision = np.array(previous_ball.decision, dtype=float)
            decision[TAU] = old.hit_time - t_est
            warm = replace(previous_ball, decision=decision)

        def elapsed() -> float:
            return time.perf_counter() - started

        def commit_time(predicted_arm_s: float) -> float:
            """When the stroke about to be planned takes effect (and starts)."""
            if c.compute_s is not None:
                return t + c.compute_s
            return t + elapsed() + ARM_TIME_MARGIN * predicted_arm_s

        # As plan_rally: when the arm cannot play the hit, the ball is re-planned with
        # the cell's smaller hitting volumes (a stroke from a moving arm, later in the
        # ball's flight, runs out of time and torque more often than one from home). With
        # measured compute no further volume is tried once MAX_REPLAN_S is spent.
        volumes = [None, *self.kinematics.cell.retries()]
        record = None
        for k, volume in enumerate(volumes):
            if k and c.compute_s is None and elapsed() > MAX_REPLAN_S:
                record.status += f"; no smaller volume tried after {elapsed() * 1e3:.0f} ms"
                break
            options = self.options if volume is None else replace(self.options, workspace=volume)
            ball = plan_ball(request, self.params, options=options, warm_start=warm)
            choice = ball.target_choice
            if request.auto and choice is not None:
                new.choice = choice  # the last try, when none has chosen yet
            if request.auto and choice is not None and choice.target is not None:
                # Chosen once, from this estimate; every later plan returns to it.
                new.chosen = (choice.target, choice.flight_time)
                request = replace(request, target=choice.target, flight_time=choice.flight_time)
            if record is None:
                record = Replan(t, 0.0, str(ball.status), estimate_time=t_est, bounced=bounced)
            record.ball_path = str(ball.solver_path)
            if ball.robust is not None:
                record.probability_legal = ball.robust.probability_legal
            if ball.hit is None:
                record.status = f"{ball.status}: {ball.message}"
                break
            hit = replace(ball.hit, time=ball.hit.time + t_est)
            predicted = max(new.arm_time_s, MIN_ARM_TIME_S)
            stroke, too_late, late = None, "", False
            for _ in range(1 if c.compute_s is not None else ARM_ATTEMPTS):
                commit = commit_time(predicted)
                too_late = self._too_late(commit, hit.time, old.hit_time, old.rejected)
                if too_late:  # no stroke can take effect in time
                    break
                q, v, a = self._reference(old.trajectory, commit)
                arm_started = time.perf_counter()
                start = ArmStart(commit, q, v, a)
                previous = old.arm_plan if old.arm_plan is not None else nominal_arm
                stroke = _plan_stroke(
                    hit, self.kinematics, self.arm_options, start, previous, self.params
                )
                if stroke.status != ARM_SOLVED and old.arm_plan is None and previous is not None:
                    stroke = _plan_stroke(
                        hit, self.kinematics, self.arm_options, start, None, self.params
                    )
                new.arm_time_s = time.perf_counter() - arm_started
                late = c.compute_s is None and t + elapsed() > commit
                if not late:
                    break
                predicted *= 2.0
            record.critical_s = elapsed()
            record.landing = ball.landing_position[0:2].copy()
            record.hit_point = np.asarray(hit.ball_position, dtype=float).copy()
            if too_late or late:
                record.dropped = True
                record.status = f"dropped: {too_late or 'computed after its start time'}"
                break
            record.arm_method = stroke.method
            if stroke.status != ARM_SOLVED:
                record.status = f"{ball.status}; arm {stroke.status}"
                continue
            # The independent check and the samples, beside the critical path: the lane
            # is busy until they end, and a stroke they reject is withdrawn (never played
            # if the verdict comes before it takes effect; replaced at once if after).
            check_started = time.perf_counter()
            arm = _check_stroke(stroke, hit, self.kinematics, self.arm_options, self.params)
            record.check_s = time.perf_counter() - check_started
            if c.compute_s is not None:
                checked = commit  # the budget covers the plan and its check
            else:
                checked = t + record.critical_s + record.check_s
            freeze = hit.time - c.freeze_s
            new.busy_until = max(new.busy_until, checked)
            if arm.status != ARM_SOLVED:
                record.status = f"{ball.status}; arm {arm.status} (independent check)"
                record.check_ok = False
                if checked <= commit:
                    continue  # withdrawn before it took effect: try a smaller volume
                new.rejected = True  # in effect already: the next update re-plans
            elif checked > freeze and not old.rejected:
                record.dropped = True
                record.status = (
                    f"dropped: its check would end at {checked:.4f} s, after its freeze "
                    f"time {freeze:.4f} s"
                )
                break
            else:
                record.check_ok = True
                record.status = str(ball.status)
            trajectory = arm.trajectory
            if checked > commit and trajectory is not stroke.trajectory:
                # The check re-solved the stroke (gentler accelerations for the torque)
                # after the first one had started: that one, which failed the check's
                # torque limit, plays on until a re-plan replaces it.
                trajectory, new.rejected, record.check_ok = stroke.trajectory, True, False
                record.status += "; torque re-solve came after the start"
                arm = replace(
                    arm, trajectory=trajectory, status=ArmStatus.FAILED,
                    message="the stroke played failed the torque check; its re-solve came "
                    "after it had started",
                )  # fmt: skip
            record.hit_time, record.applied_at = hit.time, commit
            record.compute_s = c.compute_s if c.compute_s is not None else commit - t
            record.trajectory = trajectory
            new.pending = _Pending(trajectory, arm, ball, hit.time, commit)
            break
        record.solve_time_s = elapsed()
        # Whatever it handed over, the plan held the planner for its time: the whole re-plan
        # (programs, check, smaller volumes) measured, or the budget.
        held = c.compute_s if c.compute_s is not None else record.solve_time_s
        new.busy_until = max(new.busy_until, t + held)
        if c.compute_s is not None:
            # The budget covers the whole re-plan: its programs, the check and retries.
            record.overran = record.solve_time_s > c.compute_s
        return record

    def _too_late(
        self, applied_at: float, hit_time: float, playing_hit: float | None, replacing: bool
    ) -> str:
        """Why a stroke taking effect at ``applied_at`` comes too late ('' if it does not).
        ``replacing``: the stroke in effect failed its check; its replacement may take
        effect inside the freeze window, up to the hit."""
        freeze = hit_time - self.config.freeze_s
        if (
            replacing
            and applied_at < hit_time
            and (playing_hit is None or applied_at < playing_hit)
        ):
            return ""
        if applied_at > freeze:
            return f"would take effect at {applied_at:.4f} s, after its freeze time {freeze:.4f} s"
        if playing_hit is not None and applied_at > playing_hit:
            return (
                f"would take effect at {applied_at:.4f} s, after the hit being played "
                f"at {playing_hit:.4f} s"
            )
        return ""

    def planner_state(self, context) -> _PlannerState:
        """The planner's state as it acts at the context's time."""
        return self._in_effect(
            context.get_abstract_state(self._state).get_value(), context.get_time()
        )


def _plan_stroke(hit, kinematics, options, start, previous, params) -> StrokePlan:
    """The stroke's critical path: what must be computed before it can start."""
    return plan_stroke(hit, kinematics, options=options, start=start, previous=previous)


def _check_stroke(stroke: StrokePlan, hit, kinematics, options, params) -> ArmPlan:
    """The stroke's independent check and samples (off the critical path)."""
    return finish_plan(stroke, hit, kinematics, options=options, params=params)


@dataclass
class PlayerDiagram:
    diagram: Diagram
    scene: Scene
    kinematics: ArmKinematics
    ball: BallSimulator
    camera: BallCamera
    estimator: BallEstimator
    planner: BallPlanner
    ball_log: object
    arm_log: object
    visualizer: object | None = None  # Drake's MeshcatVisualizer, with a view
    view: LiveView | None = None


def player_options(options: PlannerOptions, target) -> PlannerOptions:
    """The ball program's options in the player. With no target given (the player
    chooses it), every plan is robust — by default for the racket and table errors only
    (``request_covariance`` off: measured on real shots, counting the early estimate's
    covariance made plans move and lost returns, docs/robust.md) — and the default
    candidate grid is the player's smaller one (:data:`PLAYER_GRID`: the choice is
    charged to its first plan)."""
    if target is not None:
        return options
    if options.robust is None:
        options = replace(options, robust=RobustOptions(request_covariance=False))
    grid = options.auto_target
    if (grid.xs, grid.ys, grid.times) == (GRID_X, GRID_Y, GRID_T):
        options = replace(options, auto_target=replace(grid, **PLAYER_GRID))
    return options


def build_player(
    params: Params,
    target: np.ndarray | None,
    flight_time: float | None,
    cell: RobotCell | None = None,
    camera: CameraConfig | None = None,
    config: PlayerConfig | None = None,
    filter_config: FilterConfig | None = None,
    sample_rate: float = 1000.0,
    view: LiveView | None = None,
    options: PlannerOptions | None = None,
    reality: Reality | None = None,
) -> PlayerDiagram:
    """The whole player as one Diagram: plant, ball, camera, estimator, planner and the
    arm's inverse-dynamics controller, with exported ports ``ball_state``,
    ``detection``, ``estimate``, ``arm_state`` and ``desired_state``; with ``view``, Drake's
    ``MeshcatVisualizer`` and the ball's pose publisher draw it on ``view.meshcat``.
    ``options``: the ball program's (default: the cell's, nominal); ``reality``: the
    measured errors the simulated racket and table add at each contact (None: none)."""
    camera, config = camera or CameraConfig(), config or PlayerConfig()
    filter_config = filter_config or FilterConfig()
    builder = DiagramBuilder()
    scene = add_scene(builder, time_step=0.0, cell=cell or load_cell())
    plant = scene.plant
    kinematics = ArmKinematics(scene=scene)
    controller, _ = add_arm_controller(builder, scene, kinematics)
    _, ball = add_ball_on_racket(builder, scene, params, reality)
    visualizer = None
    if view is not None:
        visualizer, _ = add_live_view(builder, scene, ball, view)
    cam = builder.AddSystem(BallCamera(camera))
    cam.set_name("camera")
    estimator = builder.AddSystem(BallEstimator(params, camera, filter_config))
    estimator.set_name("estimator")
    planner = builder.AddSystem(
        BallPlanner(params, ArmKinematics(scene.cell), target, flight_time, config, options)
    )
    planner.set_name("planner")
    arm_state = plant.get_state_output_port()
    builder.Connect(arm_state, planner.GetInputPort("arm_state"))
    builder.Connect(
        planner.GetOutputPort("desired_state"), controller.get_input_port_desired_state()
    )
    builder.Connect(
        planner.GetOutputPort("desired_acceleration"),
        controller.get_input_port_desired_acceleration(),
    )
    builder.Connect(ball.get_output_port(), cam.GetInputPort("ball_state"))
    builder.Connect(cam.GetOutputPort("detection"), estimator.GetInputPort("detection"))
    builder.Connect(estimator.GetOutputPort("estimate"), planner.GetInputPort("estimate"))
    builder.Connect(estimator.GetOutputPort("covariance"), planner.GetInputPort("covariance"))
    builder.ExportOutput(ball.get_output_port(), "ball_state")
    builder.ExportOutput(cam.GetOutputPort("detection"), "detection")
    builder.ExportOutput(estimator.GetOutputPort("estimate"), "estimate")
    builder.ExportOutput(arm_state, "arm_state")
    builder.ExportOutput(planner.GetOutputPort("desired_state"), "desired_state")
    period = 1.0 / sample_rate
    ball_log = LogVectorOutput(ball.get_output_port(), builder, publish_period=period)
    arm_log = LogVectorOutput(arm_state, builder, publish_period=period)
    diagram = builder.Build()
    diagram.set_name("drake_tt_player")
    return PlayerDiagram(
        diagram, scene, kinematics, ball, cam, estimator, planner, ball_log, arm_log,
        visualizer, view,
    )  # fmt: skip


@dataclass
class PlayResult:
    """One ball played by the player loop, judged against the truth."""

    ok: bool  # the arm struck the ball and the return landed legally
    message: str
    camera: CameraConfig
    config: PlayerConfig
    target: np.ndarray | None  # given, or the planner's choice (None: it chose none)
    true_state: np.ndarray  # the ball's state at t = 0 (the truth)
    hit: ContactEvent | None
    landing: ContactEvent | None
    legal: bool
    landing_error_m: float | None  # to the target
    spin_true: np.ndarray | None  # the true spin just before the hit
    spin_at_hit: np.ndarray | None  # the estimate's, at its last update before the hit
    spin_error_at_hit: float | None  # relative: |ω̂ - ω| / |ω| (|ω̂ - ω| when ω = 0)
    position_rmse_m: float | None  # the estimate's position against the truth
    history: list  # (time, mean, std) of every estimator update
    detections: list  # (time, measured, true)
    replans: list[Replan]
    planned_hit: object | None  # the RacketHit of the stroke played (on the ball's clock)
    arm_plan: ArmPlan | None
    ball: BallRun
    arm_time: np.ndarray
    arm_q: np.ndarray
    wall_time_s: float
    spin_error_at_hit_rad_s: float | None = None  # absolute: |ω̂ - ω|
    # Just before the bounce on the robot's half: the true spin, the estimate's at its last
    # update before it, and its errors (relative and rad/s).
    spin_true_before_bounce: np.ndarray | None = None
    spin_before_bounce: np.ndarray | None = None
    spin_error_before_bounce: float | None = None
    spin_error_before_bounce_rad_s: float | None = None
    # The ball plan of the stroke played (its times from its estimate's; with a robust
    # planner its ``robust`` report: the predicted probability of a legal return).
    ball_plan: BallPlan | None = None
    # No target given: how the planner chose its target, at its first plan.
    target_choice: TargetChoice | None = None
    robust_options: RobustOptions | None = None  # the planner's (None: nominal)
    reality: Reality | None = None  # the errors the simulated racket and table carried

    def arm_positions(self, t: float) -> np.ndarray:
        return np.array(
            [np.interp(t, self.arm_time, self.arm_q[:, j]) for j in range(self.arm_q.shape[1])]
        )


def play(
    request: BallRequest,
    params: Params | None = None,
    cell: RobotCell | str | None = None,
    camera: CameraConfig | None = None,
    config: PlayerConfig | None = None,
    filter_config: FilterConfig | None = None,
    end_time: float | None = None,
    progress: Callable[[float, float | None], None] | None = None,
    view: LiveView | None = None,
    options: PlannerOptions | None = None,
    reality: Reality | None = None,
) -> PlayResult:
    """Plays ``request`` (the ball's true initial state, the target and the flight time)
    with the player loop: builds the player, runs it from the true state (the arm at
    home, at rest) and judges it. ``params``: the physical parameters (default: the
    defaults); ``cell``: the robot cell (a :class:`RobotCell`, or a name or file;
    default ``kr6``); ``camera``, ``config``, ``filter_config``: the camera, the planner
    and the estimator (defaults: :class:`CameraConfig`, :class:`PlayerConfig`,
    :class:`FilterConfig`; a fixed planner budget ``config.compute_s`` charges the
    estimator's fits the same unless ``filter_config.fit_compute_s`` is set, so that the
    run is reproducible). The run ends when the ball's run ends (floor, net, rest), or
    at ``end_time`` if given, else :data:`LANDING_MARGIN_S` after the planned landing of
    the stroke being played (at most :data:`MAX_RUN_S`). ``progress(t, end)`` is called
    every :data:`RUN_CHUNK_S` of simulated time with the run's end as now planned (None
    before the first stroke). With ``view`` the run is drawn on its Meshcat as it runs
    (paced at real time when ``view.live``) and recorded there. ``options``: the ball
    program's (default: the cell's, nominal; with ``robust`` set each plan keeps its
    return legal under the measured errors, and under the estimate's covariance too when
    ``robust.request_covariance``; a request without a target is played robust, see
    :func:`player_options`); ``reality``: the measured errors the simulated racket and
    table add (:class:`drake_tt.sim.reality.Reality`)."""
    if request.bounced:
        raise ValueError("request: the player plays a ball from before its bounce (bounced=False)")
    if options is not None and options.formulation != "shooting":
        raise ValueError(
            "options.formulation: the player re-plans across the bounce with the shooting "
            f"formulation, got {options.formulation!r}"
        )
    initial_state, target, flight_time = request.initial_state, request.target, request.flight_time
    params = Params() if params is None else params
    cell = load_cell(cell) if isinstance(cell, str) else cell
    if end_time is not None and not (math.isfinite(end_time) and 0.0 < end_time <= MAX_RUN_S):
        raise ValueError(f"end_time must be in (0, {MAX_RUN_S:g}] s, got {end_time}")
    started = time.perf_counter()
    camera, config = camera or CameraConfig(), config or PlayerConfig()
    filter_config = filter_config or FilterConfig()
    if config.compute_s is not None and filter_config.fit_compute_s is None:
        # A fixed budget charges the estimator's fits that budget too, so that a run with
        # one is reproducible (a measured fit time depends on the machine's load).
        filter_config = replace(filter_config, fit_compute_s=config.compute_s)
    loop = build_player(
        params, target, flight_time, cell, camera, config, filter_config, view=view,
        options=options, reality=reality,
    )  # fmt: skip
    loop.planner.warm_up()
    simulator = Simulator(loop.diagram)
    context = simulator.get_mutable_context()
    plant = loop.scene.plant
    plant_context = plant.GetMyMutableContextFromRoot(context)
    plant.SetPositions(plant_context, loop.kinematics.home)
    loop.ball.set_ball_state(loop.ball.GetMyMutableContextFromRoot(context), initial_state)
    context.SetAccuracy(DEFAULT_ACCURACY)
    speed = loop.scene.cell.max_racket_speed
    simulator.get_mutable_integrator().set_maximum_step_size(
        resolving_max_step(initial_state, params, speed)
    )
    if loop.visualizer is not None:
        simulator.set_target_realtime_rate(1.0 if view.live else 0.0)
        loop.visualizer.DeleteRecording()
        loop.visualizer.StartRecording(set_transforms_while_recording=view.live)
    simulator.Initialize()
    planner_context = loop.planner.GetMyContextFromRoot(context)

    def deadline() -> float | None:
        if end_time is not None:
            return end_time
        s = loop.planner.planner_state(planner_context)
        if s.hit_time is None or s.ball_plan is None:
            return None
        landing = s.hit_time + s.ball_plan.landing_time_after_hit
        return min(MAX_RUN_S, landing + LANDING_MARGIN_S)

    run_end = MAX_RUN_S if deadline() is None else deadline()
    while True:
        status = simulator.AdvanceTo(min(run_end, context.get_time() + RUN_CHUNK_S))
        planned = deadline()
        run_end = MAX_RUN_S if planned is None else planned
        if progress is not None:
            progress(context.get_time(), planned)
        if status.reason() == status.ReturnReason.kReachedTerminationCondition:
            break
        if context.get_time() >= run_end - 1e-12:
            break
    if loop.visualizer is not None:
        loop.visualizer.StopRecording()
        loop.visualizer.PublishRecording()
    run = collect_ball_run(simulator, loop.ball, loop.ball_log, status, 0.0)
    arm = loop.arm_log.FindLog(context)
    planner = loop.planner.planner_state(loop.planner.GetMyContextFromRoot(context))
    history = loop.estimator.history(loop.estimator.GetMyContextFromRoot(context))
    detections = loop.camera.captured(loop.camera.GetMyContextFromRoot(context))
    hit, landing, verdict = landing_after_hit(run, params)
    if target is None:  # chosen by the planner
        target = None if planner.chosen is None else planner.chosen[0]
    target = None if target is None else np.asarray(target, dtype=float)
    landing_error = None
    if landing is not None and target is not None:
        landing_error = float(np.linalg.norm(landing.position[0:2] - target))
    spin_true, spin_at, spin_error, spin_abs = _spin_before(hit, history)
    bounce = next((e for e in run.events if e.kind == EventKind.TABLE), None)
    if bounce is not None and hit is not None and bounce.time > hit.time:
        bounce = None  # the ball was struck before it bounced
    bounce_true, bounce_est, bounce_error, bounce_abs = _spin_before(bounce, history)
    rmse = None
    end = hit.time if hit is not None else run.time[-1]
    tracked = [h for h in history if h[0] <= end]  # after the hit the filter has no model
    if tracked:
        errors = []
        for t_h, mean, _ in tracked:
            truth = np.array([np.interp(t_h, run.time, run.position[:, j]) for j in range(3)])
            errors.append(float(np.sum((mean[0:3] - truth) ** 2)))
        rmse = float(np.sqrt(np.mean(errors)))
    ok = bool(verdict.legal and hit is not None)
    message = verdict.reason
    if hit is None:
        message = "the arm never struck the ball" + (
            f" (re-plans: {planner.replans[-1].status})" if planner.replans else " (no plan)"
        )
    return PlayResult(
        ok=ok,
        message=message,
        camera=camera,
        config=config,
        target=target,
        true_state=np.asarray(initial_state, dtype=float),
        hit=hit,
        landing=landing,
        legal=bool(verdict.legal),
        landing_error_m=landing_error,
        spin_true=spin_true,
        spin_at_hit=spin_at,
        spin_error_at_hit=spin_error,
        position_rmse_m=rmse,
        history=history,
        detections=detections,
        replans=planner.replans,
        planned_hit=(
            replace(planner.ball_plan.hit, time=planner.hit_time)
            if planner.ball_plan is not None and planner.ball_plan.hit is not None
            else None
        ),
        arm_plan=planner.arm_plan,
        ball_plan=planner.ball_plan,
        target_choice=planner.choice,
        robust_options=loop.planner.options.robust,
        reality=reality,
        ball=run,
        arm_time=arm.sample_times(),
        arm_q=arm.data().T[:, 0 : loop.kinematics.num_joints],
        wall_time_s=time.perf_counter() - started,
        spin_error_at_hit_rad_s=spin_abs,
        spin_true_before_bounce=bounce_true,
        spin_before_bounce=bounce_est,
        spin_error_before_bounce=bounce_error,
        spin_error_before_bounce_rad_s=bounce_abs,
    )


def _spin_before(event: ContactEvent | None, history: list):
    """The true spin just before ``event``, the estimate's at its last update at or before
    it, and the estimate's error: relative (|ω̂ - ω| / |ω|; rad/s when ω = 0) and absolute
    (rad/s). Nones when there is no event or no estimate before it."""
    if event is None:
        return None, None, None, None
    truth = np.asarray(event.spin_before, dtype=float)
    before = [h for h in history if h[0] <= event.time]
    if not before:
        return truth, None, None, None
    estimate = before[-1][1][6:9].copy()
    norm, diff = float(np.linalg.norm(truth)), float(np.linalg.norm(estimate - truth))
    return truth, estimate, diff / norm if norm > 1e-9 else diff, diff
