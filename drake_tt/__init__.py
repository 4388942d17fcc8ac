"""drake_tt: a Drake-based planner and simulator for a table-tennis-playing robot arm.

The entry points, one per job, take the request or state first, then ``params=None``
(the default physical parameters) and ``cell=None`` (the ``kr6`` robot cell):

- :func:`plan_ball` — where, when and how the racket meets a ball (the ball program);
- :func:`plan_rally` — the ball program, the arm's stroke and the closed-loop check;
- :func:`play` — one ball played by the player loop (camera, estimator, re-planning);
- :func:`rally` — two robots, one at each end, play one ball until the first fault;
- :func:`simulate_ball` — one ball's flight and bounces in the Drake simulator;
- :func:`evaluate` — many real shots planned and played on Ray (an
  :class:`~drake_tt.evaluation.evaluate.EvaluateConfig` carries its settings);
- :func:`load_params`, :func:`load_cell` — parameters and robot cells by name or file.

Returns that stay legal under the measured errors: ``PlannerOptions(robust=RobustOptions())``;
a target the planner chooses: ``BallRequest(state, None, None)`` (:class:`TargetOptions`);
a simulator with the measured errors: ``measured_reality()`` (a :class:`Reality`).

Names load on first use, so ``import drake_tt`` stays cheap.
"""

from __future__ import annotations

import importlib

# Public name -> the module that defines it.
_EXPORTS = {
    "BallParams": "drake_tt.core.params",
    "ParameterError": "drake_tt.core.params",
    "Params": "drake_tt.core.params",
    "RacketParams": "drake_tt.core.params",
    "TableGeometry": "drake_tt.core.params",
    "TableParams": "drake_tt.core.params",
    "load_params": "drake_tt.core.params",
    "presets": "drake_tt.core.params",
    "ball_state_derivative": "drake_tt.core.physics",
    "flight_acceleration": "drake_tt.core.physics",
    "kinetic_energy": "drake_tt.core.physics",
    "racket_bounce": "drake_tt.core.physics",
    "rk4_step": "drake_tt.core.physics",
    "table_bounce": "drake_tt.core.physics",
    "CellError": "drake_tt.robot.cell",
    "RobotCell": "drake_tt.robot.cell",
    "load_cell": "drake_tt.robot.cell",
    "BallRun": "drake_tt.sim.simulator",
    "BallSimulator": "drake_tt.sim.simulator",
    "ConstantVelocityRacket": "drake_tt.sim.simulator",
    "ContactEvent": "drake_tt.sim.simulator",
    "RacketState": "drake_tt.sim.simulator",
    "simulate_ball": "drake_tt.sim.simulator",
    "BallPlan": "drake_tt.planning.ball_program",
    "BallRequest": "drake_tt.planning.ball_program",
    "PlanStatus": "drake_tt.planning.ball_types",
    "PlannerOptions": "drake_tt.planning.ball_program",
    "plan_ball": "drake_tt.planning.ball_program",
    "RobustOptions": "drake_tt.planning.robust_types",
    "TargetOptions": "drake_tt.planning.target_types",
    "measured_reality": "drake_tt.planning.robust",
    "Reality": "drake_tt.sim.reality",
    "RallyPlan": "drake_tt.control.rally",
    "RallyStatus": "drake_tt.control.rally",
    "plan_rally": "drake_tt.control.rally",
    "PlayResult": "drake_tt.control.player",
    "PlayerConfig": "drake_tt.control.player",
    "play": "drake_tt.control.player",
    "rally": "drake_tt.control.match",
    "RallyResult": "drake_tt.control.match",
    "TargetStrategy": "drake_tt.control.match",
    "Fault": "drake_tt.sim.rules",
    "load_scenario": "drake_tt.robot.world",
    "CameraConfig": "drake_tt.perception.camera",
    "EvaluateConfig": "drake_tt.evaluation.evaluate",
    "evaluate": "drake_tt.evaluation.evaluate",
}

__all__ = ["__version__", *_EXPORTS]


def __getattr__(name: str):
    if name == "__version__":
        from drake_tt.core.versions import installed_version

        globals()["__version__"] = installed_version("drake_tt")
        return globals()["__version__"]
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'drake_tt' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(__all__)
