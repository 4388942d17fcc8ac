"""The closed-loop check: the simulated arm tracks the planned stroke and hits the ball.

Diagram: the MultibodyPlant (continuous) with arm, racket and table; an
``InverseDynamicsController`` (its own copy of the arm model) tracking the planned
q(t), q̇(t) with the planned q̈(t) as feed-forward; its torques saturated at the arm's
effort limits; a :class:`RacketStateFromPlant` adapter that turns the plant's state into
the racket's actual pose and velocity; the ball ``LeafSystem`` reading it. The landing
reported by :func:`run_closed_loop` comes from this run.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.controllers import InverseDynamicsController
from pydrake.systems.framework import BasicVector, DiagramBuilder, LeafSystem
from pydrake.systems.primitives import LogVectorOutput, Saturation, TrajectorySource

from drake_tt.core.params import Params
from drake_tt.planning.arm_program import ArmPlan
from drake_tt.planning.ball_program import BallPlan
from drake_tt.planning.verification import landing_after_hit
from drake_tt.robot.scene import ArmKinematics, Scene, add_scene, make_arm_plant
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

# Tracking gains (per joint): natural frequency 30 rad/s, critically damped. With the
# exact model's inverse dynamics and the planned acceleration fed forward, the gains only
# correct integration error.
KP, KD, KI = 900.0, 60.0, 0.0


class RacketStateFromPlant(LeafSystem):
    """Input ``plant_state`` [q, v] (12); output ``racket_state`` (13, as
    :class:`drake_tt.sim.simulator.RacketState`): the racket frame's actual pose and velocity."""

    def __init__(self, scene: Scene):
        super().__init__()
        self._plant = scene.plant
        self._frame = scene.racket_frame
        self._context = scene.plant.CreateDefaultContext()
        n = scene.plant.num_positions() + scene.plant.num_velocities()
        self._state_port = self.DeclareVectorInputPort("plant_state", n)
        self.DeclareVectorOutputPort("racket_state", BasicVector(RACKET_STATE_SIZE), self._Calc)

    def _Calc(self, context, output):
        x = self._state_port.Eval(context)
        self._plant.SetPositionsAndVelocities(self._context, x)
        X = self._frame.CalcPoseInWorld(self._context)
        V = self._frame.CalcSpatialVelocityInWorld(self._context)
        q = X.rotation().ToQuaternion()
        output.SetFromVector(
            np.concatenate(
                [X.translation(), [q.w(), q.x(), q.y(), q.z()], V.translational(), V.rotational()]
            )
        )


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
    arm_q: np.ndarray  # (N, 6) actual joint angles
    arm_torque_peak_fraction: float
    wall_time_s: float

    def arm_positions(self, t: float) -> np.ndarray:
        return np.array([np.interp(t, self.arm_time, self.arm_q[:, j]) for j in range(6)])


def run_closed_loop(
    ball_plan: BallPlan,
    arm_plan: ArmPlan,
    params: Params,
    extra_time: float = 0.25,
    sample_rate: float = 1000.0,
) -> ClosedLoopResult:
    """Simulates the request's ball and the arm tracking ``arm_plan`` until the return
    has landed (``extra_time`` after the planned landing) or the ball ends."""
    started = time.perf_counter()
    builder = DiagramBuilder()
    scene = add_scene(builder, time_step=0.0)
    plant = scene.plant
    controller_plant, _ = make_arm_plant()
    controller = builder.AddSystem(
        InverseDynamicsController(
            controller_plant,
            np.full(6, KP),
            np.full(6, KI),
            np.full(6, KD),
            has_reference_acceleration=True,
        )
    )
    trajectory = arm_plan.trajectory
    reference = builder.AddSystem(
        TrajectorySource(trajectory, output_derivative_order=1, zero_derivatives_beyond_limits=True)
    )
    feedforward = builder.AddSystem(TrajectorySource(trajectory.MakeDerivative(2)))
    kinematics = ArmKinematics(plant, scene.racket_frame)
    limit = kinematics.effort_limit
    saturation = builder.AddSystem(Saturation(-limit, limit))
    builder.Connect(
        plant.get_state_output_port(scene.arm), controller.get_input_port_estimated_state()
    )
    builder.Connect(reference.get_output_port(), controller.get_input_port_desired_state())
    builder.Connect(feedforward.get_output_port(), controller.get_input_port_desired_acceleration())
    builder.Connect(controller.get_output_port_control(), saturation.get_input_port())
    builder.Connect(saturation.get_output_port(), plant.get_actuation_input_port(scene.arm))
    adapter = builder.AddSystem(RacketStateFromPlant(scene))
    builder.Connect(plant.get_state_output_port(), adapter.get_input_port())
    ball = builder.AddSystem(BallSimulator(params))
    builder.Connect(adapter.get_output_port(), ball.get_racket_input_port())
    ball_log = LogVectorOutput(ball.get_output_port(), builder, publish_period=1.0 / sample_rate)
    arm_log = LogVectorOutput(
        plant.get_state_output_port(scene.arm), builder, publish_period=1.0 / sample_rate
    )
    torque_log = LogVectorOutput(
        controller.get_output_port_control(), builder, publish_period=1.0 / sample_rate
    )
    diagram = builder.Build()

    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    plant_context = plant.GetMyMutableContextFromRoot(context)
    plant.SetPositions(plant_context, scene.arm, trajectory.value(0.0)[:, 0])
    plant.SetVelocities(plant_context, scene.arm, np.zeros(6))
    ball.set_ball_state(ball.GetMyMutableContextFromRoot(context), ball_plan.request.initial_state)
    context.SetAccuracy(DEFAULT_ACCURACY)
    simulator.get_mutable_integrator().set_maximum_step_size(
        resolving_max_step(
            ball_plan.request.initial_state, params, _peak_blade_speed(arm_plan, kinematics, params)
        )
    )
    simulator.Initialize()
    end = ball_plan.hit.time + ball_plan.landing_time_after_hit + extra_time
    status = simulator.AdvanceTo(end)
    run = collect_ball_run(simulator, ball, ball_log, status, time.perf_counter() - started)
    arm = arm_log.FindLog(context)
    torques = torque_log.FindLog(context).data().T
    hit, landing, reason = landing_after_hit(run, params)
    racket_at_hit = racket_error = velocity_error = None
    if hit is not None:
        racket_at_hit = _racket_at(kinematics, arm.sample_times(), arm.data().T, hit.time)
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
        legal=reason == "legal return",
        reason=reason,
        hit=hit,
        landing=landing,
        landing_time_after_hit=landing_time,
        landing_error_m=landing_error,
        racket_at_hit=racket_at_hit,
        racket_position_error_m=racket_error,
        racket_velocity_error_m_s=velocity_error,
        ball=run,
        arm_time=arm.sample_times(),
        arm_q=arm.data().T[:, 0:6],
        arm_torque_peak_fraction=float(np.max(np.abs(torques) / limit)),
        wall_time_s=time.perf_counter() - started,
    )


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
    x = np.array([np.interp(t, times, states[:, j]) for j in range(states.shape[1])])
    X = kinematics.racket_pose(x[0:6])
    v, w = kinematics.racket_velocity(x[0:6], x[6:12])
    return RacketState(X.translation().copy(), X.rotation().matrix().copy(), v, w)
