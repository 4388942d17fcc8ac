"""The closed-loop check: the simulated arm tracks the planned stroke and hits the ball.

Diagram: the MultibodyPlant (continuous) with arm, racket and table; an
``InverseDynamicsController`` (its own copy of the arm model) tracking the planned
q(t), q̇(t) with the planned q̈(t) as feed-forward; its torques saturated at the arm's
effort limits; a :class:`RacketStateFromPlant` adapter that turns the plant's state into
the racket's actual pose and velocity; the ball ``LeafSystem`` reading it. The landing
reported by :func:`run_closed_loop` comes from this run.

With a :class:`LiveView` the diagram also draws itself on a Meshcat as it runs, the way
Drake's examples do: a ``MeshcatVisualizer`` on the plant's scene graph (arm, racket,
table) and a :class:`BallPosePublisher` for the ball, which is not in the scene graph.
Both write into the Meshcat's recording, which then replays the run.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
from pydrake.common.eigen_geometry import AngleAxis
from pydrake.geometry import Meshcat, MeshcatVisualizer, MeshcatVisualizerParams, Role
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.systems.analysis import Simulator
from pydrake.systems.controllers import InverseDynamicsController
from pydrake.systems.framework import BasicVector, Diagram, DiagramBuilder, LeafSystem
from pydrake.systems.primitives import LogVectorOutput, Saturation, TrajectorySource

from drake_tt.core.params import Params
from drake_tt.planning.arm_program import ArmPlan
from drake_tt.planning.ball_program import BallPlan
from drake_tt.planning.verification import landing_after_hit
from drake_tt.robot.cell import RobotCell
from drake_tt.robot.scene import ArmKinematics, Scene, add_scene, make_arm_plant
from drake_tt.sim.reality import Reality
from drake_tt.sim.simulator import (
    DEFAULT_ACCURACY,
    MAX_RACKET_SPEED,
    RACKET_STATE_SIZE,
    BallRun,
    BallSimulator,
    ContactEvent,
    RacketState,
    collect_ball_run,
    resolving_max_step,
)


class RacketStateFromPlant(LeafSystem):
    """Inputs ``body_poses`` and ``body_spatial_velocities`` (the plant's output ports);
    output ``racket_state`` (13, as :class:`drake_tt.sim.simulator.RacketState`): the
    racket frame's actual pose and velocity. Stateless — everything comes from the
    Context — so one diagram can be simulated from several contexts."""

    def __init__(self, scene: Scene):
        super().__init__()
        frame = scene.racket_frame
        body = frame.body()
        self._body_index = int(body.index())
        # The racket frame's fixed pose in its body (its offset never changes).
        self._X_BR = frame.GetFixedPoseInBodyFrame()
        self._p_BR = self._X_BR.translation().copy()
        self._poses = self.DeclareAbstractInputPort(
            "body_poses", scene.plant.get_body_poses_output_port().Allocate()
        )
        self._velocities = self.DeclareAbstractInputPort(
            "body_spatial_velocities",
            scene.plant.get_body_spatial_velocities_output_port().Allocate(),
        )
        self.DeclareVectorOutputPort("racket_state", BasicVector(RACKET_STATE_SIZE), self._Calc)

    def _Calc(self, context, output):
        X_WB = self._poses.Eval(context)[self._body_index]
        V_WB = self._velocities.Eval(context)[self._body_index]
        X_WR = X_WB @ self._X_BR
        o = X_WB.rotation() @ self._p_BR  # p_BoRo expressed in W
        w = V_WB.rotational()
        # v_WRo = v_WBo + ω × p_BoRo, the cross product written out (np.cross cost more
        # than the rest of this port, which the ball's racket guard reads every step).
        v = V_WB.translational() + np.array(
            [w[1] * o[2] - w[2] * o[1], w[2] * o[0] - w[0] * o[2], w[0] * o[1] - w[1] * o[0]]
        )
        q = X_WR.rotation().ToQuaternion()
        output.SetFromVector(
            np.concatenate([X_WR.translation(), [q.w(), q.x(), q.y(), q.z()], v, w])
        )


@dataclass(frozen=True)
class LiveView:
    """How the closed loop draws itself on ``meshcat``: a frame every ``publish_period``
    seconds of simulated time (the recording's frame rate is its inverse), the scene
    graph's geometry under ``prefix`` and the ball's pose at ``ball_path`` (the caller
    draws the ball's shapes under that path). With ``live`` every frame is also sent to
    the browsers as it is made; without, it is only recorded."""

    meshcat: Meshcat
    publish_period: float = 1.0 / 500.0
    prefix: str = "scene"
    ball_path: str = "ball"
    live: bool = True

    def __post_init__(self) -> None:
        if not self.publish_period > 0.0:
            raise ValueError(f"publish_period must be > 0 s, got {self.publish_period}")


def _rotation(spin: np.ndarray, duration: float) -> np.ndarray:
    """The turn by ``spin`` (rad/s, in W) over ``duration`` s."""
    angle_vector = np.asarray(spin, dtype=float) * duration
    angle = float(np.linalg.norm(angle_vector))
    if angle < 1e-12:
        return np.eye(3)
    return RotationMatrix(AngleAxis(angle, angle_vector / angle)).matrix()


class BallPosePublisher(LeafSystem):
    """Input ``ball_state`` (9: position, velocity, spin); draws the ball's pose at
    ``view.ball_path`` on ``view.meshcat`` every ``view.publish_period`` (and at
    initialisation), at the context's time in the Meshcat's recording when one is on.

    Its discrete state is the ball's orientation R_WB (9, row-major), turned by the spin
    over each period (the spin is constant in flight), so that the spin shows."""

    def __init__(self, view: LiveView):
        super().__init__()
        self._view = view
        self._input = self.DeclareVectorInputPort("ball_state", 9)
        self._orientation = self.DeclareDiscreteState(np.eye(3).ravel())
        period = view.publish_period
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._turn)
        self.DeclarePeriodicPublishEvent(period, 0.0, self._publish)
        self.DeclareInitializationPublishEvent(self._publish)

    def _turn(self, context, discrete_state):
        spin = self._input.Eval(context)[6:9]
        R = context.get_discrete_state(self._orientation).get_value().reshape(3, 3)
        turned = _rotation(spin, self._view.publish_period) @ R
        discrete_state.get_mutable_vector(self._orientation).SetFromVector(turned.ravel())

    def _publish(self, context):
        x = self._input.Eval(context)
        R = context.get_discrete_state(self._orientation).get_value().reshape(3, 3)
        # Re-orthonormalise: the product of many rotations drifts by round-off.
        u, _, vt = np.linalg.svd(R)
        X_WB = RigidTransform(RotationMatrix(u @ vt), np.asarray(x[0:3], dtype=float))
        self._view.meshcat.SetTransform(self._view.ball_path, X_WB, context.get_time())


@dataclass
class ClosedLoopResult:
    """What happened in the closed-loop simulation."""

    legal: bool
    reason: str
    hit: ContactEvent | None
    landing: ContactEvent | None
    landing_time_after_hit: float | None
    landing_error_m: float | None  # simulated vs planned landing point
    racket_at_hit: RacketState | None  # the arm's actual racket at the contact
    racket_position_error_m: float | None
    racket_velocity_error_m_s: float | None
    ball: BallRun
    arm_time: np.ndarray  # (N,)
    arm_q: np.ndarray  # (N, joints) actual joint angles
    arm_torque_peak_fraction: float
    wall_time_s: float

    def arm_positions(self, t: float) -> np.ndarray:
        return np.array(
            [np.interp(t, self.arm_time, self.arm_q[:, j]) for j in range(self.arm_q.shape[1])]
        )


@dataclass
class ClosedLoopDiagram:
    """The closed loop as a Diagram, with handles to its parts.

    Exported ports: outputs ``ball_state`` (9), ``racket_state`` (13, the arm's actual
    racket, as :class:`RacketState`), ``arm_state`` ([q, v] of the arm's joints) and
    ``arm_command`` (the saturated joint torques). The reference trajectory can be
    replaced in a context-free way with ``reference.UpdateTrajectory`` and
    ``feedforward.UpdateTrajectory`` (a re-planned stroke)."""

    diagram: Diagram
    scene: Scene
    kinematics: ArmKinematics
    ball: BallSimulator
    controller: InverseDynamicsController
    reference: TrajectorySource
    feedforward: TrajectorySource
    ball_log: object
    arm_log: object
    torque_log: object
    view: LiveView | None = None
    visualizer: MeshcatVisualizer | None = None
    ball_view: BallPosePublisher | None = None


def add_live_view(builder: DiagramBuilder, scene: Scene, ball, view: LiveView):
    """Adds Drake's ``MeshcatVisualizer`` on ``scene``'s scene graph (illustration
    geometry, under ``view.prefix``) and a :class:`BallPosePublisher` reading ``ball``'s
    state, both publishing every ``view.publish_period``. Returns (visualizer, publisher)."""
    visualizer = MeshcatVisualizer.AddToBuilder(
        builder,
        scene.scene_graph,
        view.meshcat,
        MeshcatVisualizerParams(
            publish_period=view.publish_period, role=Role.kIllustration, prefix=view.prefix
        ),
    )
    publisher = builder.AddSystem(BallPosePublisher(view))
    publisher.set_name("ball_view")
    builder.Connect(ball.get_output_port(), publisher.get_input_port())
    return visualizer, publisher


def add_arm_controller(builder: DiagramBuilder, scene: Scene, kinematics: ArmKinematics):
    """Adds the arm's inverse-dynamics controller (its own copy of the cell's model, the
    cell's gains, reference acceleration fed forward) and the saturation of its torques at
    the actuators' limits, wired from the plant's state to its actuation. The robot's
    joints are all the plant's (ArmKinematics checks it), its actuators in joint order: the
    plant's whole state and actuation ports are the robot's. Returns (controller,
    saturation); the desired state and acceleration inputs are left to the caller."""
    n, gains, plant = kinematics.num_joints, scene.cell.gains, scene.plant
    controller = builder.AddSystem(
        InverseDynamicsController(
            make_arm_plant(scene.cell)[0],
            np.full(n, gains.kp),
            np.full(n, gains.ki),
            np.full(n, gains.kd),
            has_reference_acceleration=True,
        )
    )
    controller.set_name("controller")
    limit = kinematics.effort_limit
    saturation = builder.AddSystem(Saturation(-limit, limit))
    builder.Connect(plant.get_state_output_port(), controller.get_input_port_estimated_state())
    builder.Connect(controller.get_output_port_control(), saturation.get_input_port())
    builder.Connect(saturation.get_output_port(), plant.get_actuation_input_port())
    return controller, saturation


def add_ball_on_racket(
    builder: DiagramBuilder, scene: Scene, params: Params, reality: Reality | None = None
):
    """Adds the ball system reading the racket's actual pose and velocity from the plant
    (through :class:`RacketStateFromPlant`), with ``reality``'s errors at its contacts.
    Returns (adapter, ball)."""
    plant = scene.plant
    adapter = builder.AddSystem(RacketStateFromPlant(scene))
    adapter.set_name("racket_from_plant")
    builder.Connect(plant.get_body_poses_output_port(), adapter.GetInputPort("body_poses"))
    builder.Connect(
        plant.get_body_spatial_velocities_output_port(),
        adapter.GetInputPort("body_spatial_velocities"),
    )
    ball = builder.AddSystem(BallSimulator(params, reality=reality))
    ball.set_name("ball")
    builder.Connect(adapter.get_output_port(), ball.get_racket_input_port())
    return adapter, ball


def build_closed_loop(
    arm_trajectory,
    params: Params,
    cell: RobotCell | None = None,
    sample_rate: float = 1000.0,
    view: LiveView | None = None,
) -> ClosedLoopDiagram:
    """Builds (does not run) the closed loop: the cell's continuous MultibodyPlant arm
    tracking ``arm_trajectory`` (q(t)) with an inverse-dynamics controller (its own copy of
    the arm model, the cell's gains, the planned acceleration fed forward, torques
    saturated at the actuators' limits), and the ball system reading the racket's actual
    pose and velocity from the plant. With ``view`` the diagram draws itself on its
    Meshcat (:func:`add_live_view`)."""
    builder = DiagramBuilder()
    scene = add_scene(builder, time_step=0.0, cell=cell)
    plant = scene.plant
    kinematics = ArmKinematics(scene=scene)
    controller, saturation = add_arm_controller(builder, scene, kinematics)
    reference = builder.AddSystem(
        TrajectorySource(
            arm_trajectory, output_derivative_order=1, zero_derivatives_beyond_limits=True
        )
    )
    feedforward = builder.AddSystem(TrajectorySource(arm_trajectory.MakeDerivative(2)))
    arm_state = plant.get_state_output_port()
    builder.Connect(reference.get_output_port(), controller.get_input_port_desired_state())
    builder.Connect(feedforward.get_output_port(), controller.get_input_port_desired_acceleration())
    adapter, ball = add_ball_on_racket(builder, scene, params)
    builder.ExportOutput(ball.get_output_port(), "ball_state")
    builder.ExportOutput(adapter.get_output_port(), "racket_state")
    builder.ExportOutput(arm_state, "arm_state")
    builder.ExportOutput(saturation.get_output_port(), "arm_command")
    period = 1.0 / sample_rate
    ball_log = LogVectorOutput(ball.get_output_port(), builder, publish_period=period)
    arm_log = LogVectorOutput(arm_state, builder, publish_period=period)
    torque_log = LogVectorOutput(
        controller.get_output_port_control(), builder, publish_period=period
    )
    visualizer = ball_view = None
    if view is not None:
        visualizer, ball_view = add_live_view(builder, scene, ball, view)
    return ClosedLoopDiagram(
        diagram=builder.Build(),
        scene=scene,
        kinematics=kinematics,
        ball=ball,
        controller=controller,
        reference=reference,
        feedforward=feedforward,
        ball_log=ball_log,
        arm_log=arm_log,
        torque_log=torque_log,
        view=view,
        visualizer=visualizer,
        ball_view=ball_view,
    )


@dataclass
class ClosedLoopRun:
    """A finished simulation of a :class:`ClosedLoopDiagram`."""

    ball: BallRun
    arm_time: np.ndarray
    arm_state: np.ndarray  # (N, 2 joints): [q, v]
    torque: np.ndarray  # (N, joints), before saturation
    wall_time_s: float


def simulate_closed_loop(
    loop: ClosedLoopDiagram,
    ball_state: np.ndarray,
    end_time: float,
    q0: np.ndarray | None = None,
    v0: np.ndarray | None = None,
    racket_speed: float | None = None,
    start_time: float = 0.0,
    realtime_rate: float = 0.0,
) -> ClosedLoopRun:
    """Runs ``loop`` from the ball's state and the arm's at ``start_time`` (default: the
    reference's there, at rest) until ``end_time`` or the ball's run ends. ``racket_speed``
    bounds the blade's speed for the integrator's step (default: the cell's largest racket
    speed). ``realtime_rate`` paces the simulator (1: as fast as real time at most, for a
    live view; 0: as fast as it can). A loop built with a :class:`LiveView` replaces its
    Meshcat's recording with this run's and publishes it."""
    started = time.perf_counter()
    kinematics = loop.kinematics
    n = kinematics.num_joints
    simulator = Simulator(loop.diagram)
    context = simulator.get_mutable_context()
    context.SetTime(start_time)
    plant = loop.scene.plant
    plant_context = plant.GetMyMutableContextFromRoot(context)
    reference = loop.reference.get_output_port().Eval(loop.reference.GetMyContextFromRoot(context))
    plant.SetPositions(plant_context, reference[0:n] if q0 is None else q0)
    plant.SetVelocities(plant_context, np.zeros(n) if v0 is None else v0)
    loop.ball.set_ball_state(loop.ball.GetMyMutableContextFromRoot(context), ball_state)
    context.SetAccuracy(DEFAULT_ACCURACY)
    speed = loop.scene.cell.max_racket_speed if racket_speed is None else racket_speed
    simulator.get_mutable_integrator().set_maximum_step_size(
        resolving_max_step(ball_state, loop.ball.params, speed)
    )
    simulator.set_target_realtime_rate(realtime_rate)
    if loop.visualizer is not None:
        loop.visualizer.DeleteRecording()
        loop.visualizer.StartRecording(set_transforms_while_recording=loop.view.live)
    simulator.Initialize()
    status = simulator.AdvanceTo(end_time)
    if loop.visualizer is not None:
        loop.visualizer.StopRecording()
        loop.visualizer.PublishRecording()
    wall = time.perf_counter() - started
    run = collect_ball_run(simulator, loop.ball, loop.ball_log, status, wall)
    arm = loop.arm_log.FindLog(context)
    torques = loop.torque_log.FindLog(context).data().T
    return ClosedLoopRun(run, arm.sample_times(), arm.data().T, torques, wall)


def judge_closed_loop(
    loop: ClosedLoopDiagram, run: ClosedLoopRun, ball_plan: BallPlan, params: Params
) -> ClosedLoopResult:
    """Where the simulated return went, against the plan: legal or not and why, landing
    errors, the racket's actual state at the hit against the planned one."""
    kinematics = loop.kinematics
    n = kinematics.num_joints
    hit, landing, verdict = landing_after_hit(run.ball, params)
    reason = verdict.reason
    racket_at_hit = racket_error = velocity_error = None
    if hit is not None:
        racket_at_hit = _racket_at(kinematics, run.arm_time, run.arm_state, hit.time)
        racket_error = float(np.linalg.norm(racket_at_hit.position - ball_plan.hit.racket_position))
        velocity_error = float(
            np.linalg.norm(racket_at_hit.velocity - ball_plan.hit.racket_velocity)
        )
    landing_time = landing_error = None
    if landing is not None and hit is not None:
        landing_time = landing.time - hit.time
        landing_error = float(
            np.linalg.norm(landing.position[0:2] - ball_plan.landing_position[0:2])
        )
    return ClosedLoopResult(
        legal=verdict.legal,
        reason=reason,
        hit=hit,
        landing=landing,
        landing_time_after_hit=landing_time,
        landing_error_m=landing_error,
        racket_at_hit=racket_at_hit,
        racket_position_error_m=racket_error,
        racket_velocity_error_m_s=velocity_error,
        ball=run.ball,
        arm_time=run.arm_time,
        arm_q=run.arm_state[:, 0:n],
        arm_torque_peak_fraction=float(np.max(np.abs(run.torque) / kinematics.effort_limit)),
        wall_time_s=run.wall_time_s,
    )


def run_closed_loop(
    ball_plan: BallPlan,
    arm_plan: ArmPlan,
    params: Params,
    extra_time: float = 0.25,
    sample_rate: float = 1000.0,
    cell: RobotCell | None = None,
    view: LiveView | None = None,
    realtime_rate: float = 0.0,
) -> ClosedLoopResult:
    """Builds, runs and judges the closed loop of one planned rally: the request's ball
    and the arm tracking ``arm_plan`` until the return has landed (``extra_time`` after
    the planned landing) or the ball's run ends. With ``view`` the run is drawn on its
    Meshcat and recorded there; ``realtime_rate`` as in :func:`simulate_closed_loop`."""
    started = time.perf_counter()
    loop = build_closed_loop(arm_plan.trajectory, params, cell, sample_rate, view)
    end = ball_plan.hit.time + ball_plan.landing_time_after_hit + extra_time
    speed = _peak_blade_speed(arm_plan, loop.kinematics, params)
    run = simulate_closed_loop(
        loop,
        ball_plan.request.initial_state,
        end,
        racket_speed=speed,
        realtime_rate=realtime_rate,
    )
    result = judge_closed_loop(loop, run, ball_plan, params)
    result.wall_time_s = time.perf_counter() - started
    return result


def _peak_blade_speed(arm_plan: ArmPlan, kinematics: ArmKinematics, params: Params) -> float:
    """The fastest any point of the blade moves along the planned stroke (m/s), with a
    20 % margin for tracking error; at most :data:`MAX_RACKET_SPEED`."""
    peak = 0.0
    for q, qd in zip(arm_plan.q, arm_plan.qdot, strict=True):
        v, w = kinematics.racket_velocity(q, qd)
        peak = max(peak, float(np.linalg.norm(v) + np.linalg.norm(w) * params.racket.radius))
    return min(1.2 * peak, MAX_RACKET_SPEED)


def _racket_at(kinematics: ArmKinematics, times, states, t) -> RacketState:
    """The racket's pose and velocity at time t, from the arm's logged state."""
    n = kinematics.num_joints
    x = np.array([np.interp(t, times, states[:, j]) for j in range(states.shape[1])])
    X = kinematics.racket_pose(x[0:n])
    v, w = kinematics.racket_velocity(x[0:n], x[n : 2 * n])
    return RacketState(X.translation().copy(), X.rotation().matrix().copy(), v, w)
