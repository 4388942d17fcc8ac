"""drake_tt: a Drake-based planner and simulator for a table-tennis-playing robot arm.

The layers, bottom up: :mod:`drake_tt.core.params` (parameters), :mod:`drake_tt.core.physics`
(ball flight and bounce maps, scalar-agnostic), :mod:`drake_tt.sim.simulator` (the ball
``LeafSystem``), and :mod:`drake_tt.app.cli` (the ``drake-tt`` command).
"""

from drake_tt.core.params import (
    BallParams,
    ParameterError,
    Params,
    RacketParams,
    TableGeometry,
    TableParams,
    load_params,
)
from drake_tt.core.physics import (
    ball_state_derivative,
    flight_acceleration,
    kinetic_energy,
    racket_bounce,
    rk4_step,
    table_bounce,
)
from drake_tt.core.versions import __version__
from drake_tt.planning.ball_program import BallPlan, BallRequest, PlannerOptions, plan_ball
from drake_tt.sim.simulator import (
    BallRun,
    BallSimulator,
    ConstantVelocityRacket,
    ContactEvent,
    RacketState,
    simulate_ball,
)

__all__ = [
    "__version__",
    "BallPlan",
    "BallRequest",
    "PlannerOptions",
    "plan_ball",
    "BallParams",
    "BallRun",
    "BallSimulator",
    "ConstantVelocityRacket",
    "ContactEvent",
    "ParameterError",
    "Params",
    "RacketParams",
    "RacketState",
    "TableGeometry",
    "TableParams",
    "ball_state_derivative",
    "flight_acceleration",
    "kinetic_energy",
    "load_params",
    "racket_bounce",
    "rk4_step",
    "simulate_ball",
    "table_bounce",
]
