"""A rally between two robots: one world, one ball, one clock — one Drake Diagram.

    world plant (two robots, the table) ──body poses──→ racket adapters ─→ ball (2 rackets)
    per robot:  ball_state ─→ to its frame ─→ camera ─→ tracking estimator ─→ planner
                plant state ─→ its joints ─→ inverse-dynamics controller ─→ the plant's actuation

Each robot is the player loop of :mod:`drake_tt.control.player` — its own camera, its own
estimator (:class:`~drake_tt.perception.tracking.TrackingEstimator`, which follows one
incoming ball after another) and its own planner, every plan charged its compute time —
working in its own frame S (the far robot's is W turned half a turn about z,
:mod:`drake_tt.robot.world`), so that both plan as the near robot does. Both arms move at
once: after its hit a robot's stroke recovers to its ready pose while the other robot
plans and swings. The ball is never reset: each return is the other robot's incoming
ball, with the spin, speed and placement its striker gave it, and the rules
(:func:`drake_tt.sim.rules.call_rally`) are called on the one ball's events.

:func:`rally` runs one rally from a serve or a launcher ball and returns a
:class:`RallyResult`.
"""

from __future__ import annotations

import enum
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.controllers import InverseDynamicsController
from pydrake.systems.framework import BasicVector, Diagram, DiagramBuilder, LeafSystem
from pydrake.systems.primitives import LogVectorOutput, MatrixGain, Multiplexer, Saturation

from drake_tt.control.closed_loop import LiveView, RacketStateFromPlant, add_live_view
from drake_tt.control.player import BallPlanner, PlayerConfig, _PlannerState
from drake_tt.core.params import Params
from drake_tt.perception.camera import BallCamera, CameraConfig
from drake_tt.perception.estimator import FilterConfig
from drake_tt.perception.tracking import TrackingEstimator
from drake_tt.planning.ball_types import PlannerOptions
from drake_tt.planning.robust_types import RobustOptions
from drake_tt.planning.target_types import GRID_T, PLAYER_GRID, TargetOptions
from drake_tt.robot.cell import CellError, load_cell
from drake_tt.robot.scene import ArmKinematics, make_arm_plant
from drake_tt.robot.world import (
    ENDS,
    RallyScenario,
    World,
    WorldRobot,
    add_world,
    load_scenario,
    point_in_world,
    racket_x_range,
    to_side,
)
from drake_tt.sim.events import ContactEvent
from drake_tt.sim.racket import RacketState
from drake_tt.sim.reality import Reality
from drake_tt.sim.rules import FAR, CalledShot, RallyCall, RallyEnd, call_rally
from drake_tt.sim.simulator import (
    DEFAULT_ACCURACY,
    BallRun,
    BallSimulator,
    collect_ball_run,
    resolving_max_step,
)


class TargetStrategy(str, enum.Enum):
    """Where each robot aims its returns."""

    CENTER = "center"  # the middle of the other half, the flight time chosen (cooperative)
    AUTO = "auto"  # the player's choice on its grid: probably legal and hard to reach
    FIXED = "fixed"  # a given target and flight time, in the striker's frame

    def __str__(self) -> str:
        return self.value


# The robust margins of every plan by default: the racket and table errors (the estimate's
# covariance off, as in play: counting it moved the plans and lost returns).
RALLY_ROBUST = RobustOptions(request_covariance=False)
CENTER_TARGET = (0.8, 0.0)  # m, in the striker's frame: the middle of the other half
MAX_SHOTS = 1000  # the most shots a rally may be asked for
SHOT_TIME_S = 3.0  # the run's time allowed per shot asked for (a shot takes ~1 s)
# Simulated time between calls of the rules, progress reports and the integrator's
# maximum step set anew (far shorter than the time between two hits).
CHECK_S = 0.05
SAMPLE_RATE_HZ = 500.0  # the logs' rate (ball, arms)


class ToSide(LeafSystem):
    """Input ``ball_state`` (9, W); output ``ball_state`` (9) in the frame of the robot at
    ``end``."""

    def __init__(self, end: str):
        super().__init__()
        self._end = end
        self._input = self.DeclareVectorInputPort("ball_state", 9)
        self.DeclareVectorOutputPort("ball_state", BasicVector(9), self._Calc)

    def _Calc(self, context, output):
        output.SetFromVector(to_side(self._input.Eval(context), self._end))


def robot_state_selection(world: World, robot: WorldRobot) -> np.ndarray:
    """The matrix that takes the world plant's state [q, v] to one robot's [q, v] in its
    cell's order (a Drake ``MatrixGain``: the selection runs in C++ at every derivative
    evaluation)."""
    nq = world.plant.num_positions()
    rows = np.concatenate([robot.position_indices, nq + robot.velocity_indices])
    D = np.zeros((len(rows), nq + world.plant.num_velocities()))
    D[np.arange(len(rows)), rows] = 1.0
    return D


def actuation_placement(world: World) -> np.ndarray:
    """The matrix that places the robots' torques, stacked in robot order (each in its
    cell's order), into the world plant's actuation vector."""
    sizes = [len(r.actuator_indices) for r in world.robots]
    D = np.zeros((world.plant.num_actuated_dofs(), sum(sizes)))
    column = 0
    for robot in world.robots:
        for index in robot.actuator_indices:
            D[index, column] = 1.0
            column += 1
    return D


class RallyPlanner(BallPlanner):
    """The player's planner for one ball after another: input ``track`` (the tracking
    estimator's); on a new track it starts afresh — its target chosen anew, its first plan
    warm-started from the nominal one — while the arm goes on with the stroke in effect
    (the last one's recovery to the ready pose). Each finished track's planner state is
    kept in :attr:`_PlannerState.shots`."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self._track = self.DeclareVectorInputPort("track", 1)

    def _stored(self, context) -> _PlannerState:
        s = super()._stored(context)
        track = int(round(self._track.Eval(context)[0]))
        if track == s.track:
            return s
        now = self._in_effect(s, context.get_time())
        shots = s.shots + ((s.track, s.track_started, now),) if s.track > 0 else s.shots
        return _PlannerState(
            trajectory=now.trajectory, arm_time_s=now.arm_time_s, busy_until=now.busy_until,
            track=track, track_started=context.get_time(), shots=shots,
        )  # fmt: skip

    def tracks(self, context) -> list[tuple[int, float, _PlannerState]]:
        """(track, start time, planner state) of every track, the current one last."""
        s = self.planner_state(context)
        return [*s.shots, (s.track, s.track_started, s)] if s.track > 0 else list(s.shots)


@dataclass
class RallyRobot:
    """One robot's systems in the rally diagram."""

    robot: WorldRobot
    kinematics: ArmKinematics  # its own plant, in its frame S
    camera: BallCamera
    estimator: TrackingEstimator
    planner: RallyPlanner
    arm_log: object  # [q, v] of its joints, in its cell's order


@dataclass
class RallyDiagram:
    diagram: Diagram
    world: World
    ball: BallSimulator
    robots: tuple[RallyRobot, ...]
    ball_log: object
    visualizer: object | None = None
    view: LiveView | None = None


def build_rally(
    params: Params,
    scenario: RallyScenario,
    cameras: tuple[CameraConfig, CameraConfig],
    config: PlayerConfig,
    filter_config: FilterConfig,
    options: tuple[PlannerOptions | None, PlannerOptions | None] = (None, None),
    targets: tuple = ((None, None), (None, None)),
    reality: Reality | None = None,
    view: LiveView | None = None,
) -> RallyDiagram:
    """The rally as one Diagram (module doc). ``targets``: each robot's (target, flight
    time) in its own frame, (None, None) for its planner's choice."""
    builder = DiagramBuilder()
    world = add_world(builder, scenario)
    plant = world.plant
    zones = tuple(racket_x_range(r, params.racket.radius) for r in world.robots)
    # No step-bounding event: the rally's Simulator sets the integrator's maximum step.
    ball = builder.AddSystem(
        BallSimulator(params, step_bound=None, reality=reality, rackets=2, racket_zones=zones)
    )
    ball.set_name("ball")
    torques = builder.AddSystem(Multiplexer([len(r.actuator_indices) for r in world.robots]))
    torques.set_name("torques")
    actuation = builder.AddSystem(MatrixGain(actuation_placement(world)))
    actuation.set_name("actuation")
    builder.Connect(torques.get_output_port(), actuation.get_input_port())
    builder.Connect(actuation.get_output_port(), plant.get_actuation_input_port())
    robots = []
    for i, robot in enumerate(world.robots):
        cell = robot.cell
        kinematics = ArmKinematics(cell)
        adapter = builder.AddSystem(RacketStateFromPlant(robot))
        adapter.set_name(f"racket_{robot.name}")
        builder.Connect(plant.get_body_poses_output_port(), adapter.GetInputPort("body_poses"))
        builder.Connect(
            plant.get_body_spatial_velocities_output_port(),
            adapter.GetInputPort("body_spatial_velocities"),
        )
        builder.Connect(adapter.get_output_port(), ball.get_racket_input_port(i))
        state = builder.AddSystem(MatrixGain(robot_state_selection(world, robot)))
        state.set_name(f"state_{robot.name}")
        builder.Connect(plant.get_state_output_port(), state.get_input_port())
        n, gains = kinematics.num_joints, cell.gains
        controller = builder.AddSystem(
            InverseDynamicsController(
                make_arm_plant(cell)[0], np.full(n, gains.kp), np.full(n, gains.ki),
                np.full(n, gains.kd), has_reference_acceleration=True,
            )
        )  # fmt: skip
        controller.set_name(f"controller_{robot.name}")
        limit = kinematics.effort_limit
        saturation = builder.AddSystem(Saturation(-limit, limit))
        builder.Connect(state.get_output_port(), controller.get_input_port_estimated_state())
        builder.Connect(controller.get_output_port_control(), saturation.get_input_port())
        builder.Connect(saturation.get_output_port(), torques.get_input_port(i))
        frame = builder.AddSystem(ToSide(robot.end))
        frame.set_name(f"to_{robot.name}")
        builder.Connect(ball.get_output_port(), frame.get_input_port())
        camera = builder.AddSystem(BallCamera(cameras[i]))
        camera.set_name(f"camera_{robot.name}")
        estimator = builder.AddSystem(TrackingEstimator(params, cameras[i], filter_config))
        estimator.set_name(f"estimator_{robot.name}")
        target, flight_time = targets[i]
        planner = builder.AddSystem(
            RallyPlanner(
                params, kinematics, target, flight_time, config,
                options[i] or PlannerOptions.for_cell(cell),
            )
        )  # fmt: skip
        planner.set_name(f"planner_{robot.name}")
        builder.Connect(frame.get_output_port(), camera.GetInputPort("ball_state"))
        builder.Connect(camera.GetOutputPort("detection"), estimator.GetInputPort("detection"))
        for port in ("estimate", "covariance", "track"):
            builder.Connect(estimator.GetOutputPort(port), planner.GetInputPort(port))
        builder.Connect(state.get_output_port(), planner.GetInputPort("arm_state"))
        builder.Connect(
            planner.GetOutputPort("desired_state"), controller.get_input_port_desired_state()
        )
        builder.Connect(
            planner.GetOutputPort("desired_acceleration"),
            controller.get_input_port_desired_acceleration(),
        )
        period = 1.0 / SAMPLE_RATE_HZ
        arm_log = LogVectorOutput(state.get_output_port(), builder, publish_period=period)
        robots.append(RallyRobot(robot, kinematics, camera, estimator, planner, arm_log))
    visualizer = None
    if view is not None:
        visualizer, _ = add_live_view(builder, world, ball, view)
    ball_log = LogVectorOutput(ball.get_output_port(), builder, publish_period=1.0 / SAMPLE_RATE_HZ)
    diagram = builder.Build()
    diagram.set_name("drake_tt_rally")
    return RallyDiagram(diagram, world, ball, tuple(robots), ball_log, visualizer, view)


@dataclass
class ShotRecord:
    """One shot of a rally, as called and as planned. Positions in W."""

    index: int
    hitter: int  # 0: the near robot, 1: the far one
    robot: str  # its name in the scenario
    hit: ContactEvent
    landing: ContactEvent | None
    legal: bool | None  # None: in flight when the rally ended
    racket_position: np.ndarray  # the actual racket frame's origin at the hit (W)
    racket_normal: np.ndarray  # its face normal (W)
    racket_velocity: np.ndarray  # its origin's velocity (W)
    target: np.ndarray | None  # where the plan aimed (W), None: no plan
    planned_landing: np.ndarray | None  # (W)
    landing_error_m: float | None  # the landing to the target
    edge_margin_m: float | None  # the landing's distance inside the table's nearest edge
    net_clearance_m: float | None  # the ball's lowest gap over the net as it crossed
    probability_legal: float | None  # the robust plan's prediction
    replans: list  # the planner's records for this ball (player.Replan)
    track_started: float  # s: when the robot's estimator started following this ball


@dataclass
class RallyResult:
    """A rally between two robots."""

    call: RallyCall
    shots: list[ShotRecord]
    serve_state: np.ndarray  # the ball's state at t = 0 (W)
    serve: bool  # a serve (else a launcher ball)
    serve_id: int | None  # the real serve's record, if one
    ball: BallRun
    arm_time: list[np.ndarray]  # per robot
    arm_q: list[np.ndarray]
    robot_names: tuple[str, str]
    cameras: tuple[CameraConfig, CameraConfig]
    config: PlayerConfig
    reality: Reality | None
    scenario: str
    max_shots: int
    wall_time_s: float  # the whole call: building the diagram, warming up, the run
    simulated_s: float
    setup_s: float = 0.0  # of the wall time: building the diagram and warming the planners
    strategy: TargetStrategy = TargetStrategy.CENTER
    robust_options: RobustOptions | None = None

    @property
    def length(self) -> int:
        """Shots that landed legally."""
        return sum(1 for s in self.shots if s.legal)

    @property
    def real_time_factor(self) -> float:
        """The run's wall time (the setup left out) over its simulated time."""
        run = self.wall_time_s - self.setup_s
        return run / self.simulated_s if self.simulated_s > 0.0 else math.inf


def rally(
    ball: np.ndarray,
    serve: bool = True,
    params: Params | None = None,
    scenario: RallyScenario | str | None = None,
    camera: CameraConfig | None = None,
    config: PlayerConfig | None = None,
    filter_config: FilterConfig | None = None,
    strategy: TargetStrategy | str = TargetStrategy.CENTER,
    target: tuple | None = None,
    robust: RobustOptions | None = RALLY_ROBUST,
    target_options: TargetOptions | None = None,
    reality: Reality | None = None,
    max_shots: int = 50,
    view: LiveView | None = None,
    progress: Callable[[float, int], None] | None = None,
    serve_id: int | None = None,
) -> RallyResult:
    """Plays one rally from ``ball`` (its state at t = 0 in W, leaving the far end towards
    the near robot): a serve when ``serve`` (it must bounce on the far half first), else a
    launcher ball. ``scenario``: the world (default
    :data:`~drake_tt.robot.world.DEFAULT_SCENARIO`); ``camera``: both robots' camera (the
    far robot's seed is ``camera.seed + 1``); ``config``, ``filter_config``: as
    :func:`~drake_tt.control.player.play`. ``strategy``: where the robots aim
    (:class:`TargetStrategy`; ``target`` = (target, flight time) in the striker's frame
    for FIXED, ``target_options`` the choice's weight and grid for AUTO); ``robust``: the
    margins every plan keeps (None: nominal plans, FIXED only); ``reality``: the measured
    racket and table errors; ``max_shots``: the rally ends without fault when that many
    shots have landed. ``progress(t, shots)`` is called every :data:`CHECK_S` of
    simulated time."""
    started = time.perf_counter()
    params = Params() if params is None else params
    if isinstance(max_shots, bool) or not isinstance(max_shots, (int, np.integer)):
        raise ValueError(f"max_shots must be an integer, got {max_shots!r}")
    if not 1 <= max_shots <= MAX_SHOTS:
        raise ValueError(f"max_shots {max_shots} is outside [1, {MAX_SHOTS}]")
    ball = np.asarray(ball, dtype=float)
    if ball.shape != (9,) or not np.all(np.isfinite(ball)):
        raise ValueError("ball: the state must be 9 finite numbers [p, v, ω]")
    if not (ball[0] > 0.0 and ball[3] < 0.0):
        raise ValueError(
            f"ball: must leave the far end (x > 0) towards the near robot (v_x < 0), got "
            f"x = {ball[0]:g} m, v_x = {ball[3]:g} m/s"
        )
    if not isinstance(scenario, RallyScenario):
        scenario = load_scenario(scenario)
    camera, config = camera or CameraConfig(), config or PlayerConfig()
    filter_config = filter_config or FilterConfig()
    if config.compute_s is not None and filter_config.fit_compute_s is None:
        filter_config = replace(filter_config, fit_compute_s=config.compute_s)
    cameras = (camera, replace(camera, seed=(camera.seed + 1) % 2**32))
    strategy = TargetStrategy(strategy)
    aim, grid = (None, None), target_options or TargetOptions(**PLAYER_GRID)
    if strategy is TargetStrategy.FIXED:
        if target is None:
            raise ValueError("target: a fixed strategy needs (target, flight time)")
        aim = (np.asarray(target[0], dtype=float), float(target[1]))
    elif target is not None:
        raise ValueError(f"target: only with the fixed strategy, not {strategy}")
    elif robust is None:
        raise ValueError(f"robust: the {strategy} strategy chooses by the robust margins")
    if strategy is TargetStrategy.CENTER:
        grid = replace(
            grid, xs=(CENTER_TARGET[0],), ys=(CENTER_TARGET[1],), times=GRID_T, weight=0.0
        )
    cells = {}
    for entry in scenario.robots:
        try:
            cells[entry.end] = load_cell(entry.cell)
        except CellError as err:
            where = scenario.source or "(built)"
            raise CellError(f"scenario {where}: robot {entry.name}: {err}") from None
    options = tuple(
        PlannerOptions.for_cell(cells[end], robust=robust, auto_target=grid) for end in ENDS
    )
    loop = build_rally(
        params, scenario, cameras, config, filter_config,
        options=options, targets=(aim, aim), reality=reality, view=view,
    )  # fmt: skip
    for r in loop.robots:
        r.planner.warm_up()
    simulator = Simulator(loop.diagram)
    context = simulator.get_mutable_context()
    plant = loop.world.plant
    plant_context = plant.GetMyMutableContextFromRoot(context)
    q = plant.GetPositions(plant_context)
    for r in loop.robots:
        q[r.robot.position_indices] = r.kinematics.home
    plant.SetPositions(plant_context, q)
    loop.ball.set_ball_state(loop.ball.GetMyMutableContextFromRoot(context), ball)
    context.SetAccuracy(DEFAULT_ACCURACY)
    speed = max(r.robot.cell.max_racket_speed for r in loop.robots)
    integrator = simulator.get_mutable_integrator()
    integrator.set_maximum_step_size(resolving_max_step(ball, params, speed))
    if loop.visualizer is not None:
        simulator.set_target_realtime_rate(1.0 if view.live else 0.0)
        loop.visualizer.DeleteRecording()
        loop.visualizer.StartRecording(set_transforms_while_recording=view.live)
    simulator.Initialize()
    setup_s = time.perf_counter() - started
    ball_context = loop.ball.GetMyContextFromRoot(context)
    end_time = min(SHOT_TIME_S * (max_shots + 1), SHOT_TIME_S * MAX_SHOTS)
    geometry = params.geometry
    status = None
    while True:
        # The longest step that steps over no contact, from the ball as it is now: it
        # bounds one hit's gain (a rally's ball gains speed from hit to hit, and no chunk
        # holds two hits).
        state = loop.ball.get_output_port().Eval(ball_context)
        integrator.set_maximum_step_size(resolving_max_step(state, params, speed))
        status = simulator.AdvanceTo(min(end_time, context.get_time() + CHECK_S))
        call = call_rally(loop.ball.events(ball_context), geometry, serve, FAR, max_shots)
        if progress is not None:
            progress(context.get_time(), len(call.shots))
        if call.end is not RallyEnd.UNDECIDED:
            break
        if status.reason() == status.ReturnReason.kReachedTerminationCondition:
            break
        if context.get_time() >= end_time - 1e-12:
            break
    if loop.visualizer is not None:
        loop.visualizer.StopRecording()
        loop.visualizer.PublishRecording()
    run = collect_ball_run(simulator, loop.ball, loop.ball_log, status, 0.0)
    shots = [_record(shot, loop, context, run, params) for shot in call.shots]
    arm_time, arm_q = [], []
    for r in loop.robots:
        log = r.arm_log.FindLog(context)
        arm_time.append(log.sample_times())
        arm_q.append(log.data().T[:, 0 : r.kinematics.num_joints])
    return RallyResult(
        call=call, shots=shots, serve_state=ball, serve=serve, serve_id=serve_id, ball=run,
        arm_time=arm_time, arm_q=arm_q,
        robot_names=tuple(r.robot.name for r in loop.robots), cameras=cameras, config=config,
        reality=reality, scenario=scenario.source or "(built)", max_shots=int(max_shots),
        wall_time_s=time.perf_counter() - started,
        simulated_s=float(context.get_time()), setup_s=setup_s,
        strategy=strategy, robust_options=loop.robots[0].planner.options.robust,
    )  # fmt: skip


def _record(shot: CalledShot, loop: RallyDiagram, context, run: BallRun, params) -> ShotRecord:
    r = loop.robots[shot.hitter]
    end = r.robot.end
    tracks = r.planner.tracks(r.planner.GetMyContextFromRoot(context))
    before = [tr for tr in tracks if tr[1] <= shot.hit.time]
    track, state = (before[-1][0], before[-1][2]) if before else (0, None)
    # When the estimator started following this ball (the planner starts on it at its
    # next update).
    starts = dict(r.estimator.starts(r.estimator.GetMyContextFromRoot(context)))
    track_started = starts.get(track, math.nan)
    racket_state = _racket_at(r, context, shot.hit.time)
    target = planned = None
    probability = None
    replans = []
    if state is not None:
        # In W, as every position of the record (the far robot planned in its own frame).
        replans = [
            replace(
                p,
                landing=None if p.landing is None else point_in_world(p.landing, end),
                hit_point=None if p.hit_point is None else point_in_world(p.hit_point, end),
            )
            for p in state.replans
        ]
        aim = state.chosen[0] if state.chosen is not None else None
        if aim is None and r.planner.target is not None:
            aim = r.planner.target
        if aim is not None:
            target = point_in_world(aim, end)
        if state.ball_plan is not None:
            planned = point_in_world(state.ball_plan.landing_position[0:2], end)
            if state.ball_plan.robust is not None:
                probability = float(state.ball_plan.robust.probability_legal)
    landing = shot.landing
    error = edge = None
    geometry = params.geometry
    if landing is not None:
        p = landing.position
        if target is not None:
            error = float(np.linalg.norm(p[0:2] - target))
        edge = float(min(geometry.half_length - abs(p[0]), geometry.half_width - abs(p[1])))
    clearance = _net_clearance(run, shot, params)
    return ShotRecord(
        index=shot.index, hitter=shot.hitter, robot=r.robot.name, hit=shot.hit,
        landing=landing, legal=shot.legal, racket_position=racket_state.position,
        racket_normal=racket_state.normal, racket_velocity=racket_state.velocity,
        target=target, planned_landing=planned, landing_error_m=error, edge_margin_m=edge,
        net_clearance_m=clearance, probability_legal=probability, replans=replans,
        track_started=float(track_started),
    )  # fmt: skip


def _racket_at(r: RallyRobot, context, t: float) -> RacketState:
    """The robot's actual racket at t: its logged joint state (interpolated) through the
    world plant's forward kinematics."""
    log = r.arm_log.FindLog(context)
    times, data = log.sample_times(), log.data()
    x = np.array([np.interp(t, times, data[j]) for j in range(data.shape[0])])
    plant = r.robot.plant
    plant_context = plant.CreateDefaultContext()
    n = len(r.robot.position_indices)
    q, v = plant.GetPositions(plant_context), plant.GetVelocities(plant_context)
    q[r.robot.position_indices], v[r.robot.velocity_indices] = x[:n], x[n:]
    plant.SetPositions(plant_context, q)
    plant.SetVelocities(plant_context, v)
    frame = r.robot.racket_frame
    X = frame.CalcPoseInWorld(plant_context)
    V = frame.CalcSpatialVelocityInWorld(plant_context)
    return RacketState(
        X.translation().copy(), X.rotation().matrix().copy(),
        V.translational().copy(), V.rotational().copy(),
    )  # fmt: skip


def _net_clearance(run: BallRun, shot: CalledShot, params: Params) -> float | None:
    """The ball's lowest gap (surface to the net's top) where it crossed the net after
    the hit and before its landing; None when it did not cross."""
    t0 = shot.hit.time
    t1 = shot.landing.time if shot.landing is not None else run.time[-1]
    inside = (run.time >= t0) & (run.time <= t1)
    x, z = run.position[inside, 0], run.position[inside, 2]
    crossing = np.nonzero(np.sign(x[:-1]) != np.sign(x[1:]))[0]
    if len(crossing) == 0:
        return None
    k = crossing[0]
    s = x[k] / (x[k] - x[k + 1])
    height = z[k] + s * (z[k + 1] - z[k])
    return float(height - params.ball.radius - params.geometry.net_height)
