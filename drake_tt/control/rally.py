"""The whole plan: ball program → arm program → closed-loop simulation."""

from __future__ import annotations

import enum
import time
from dataclasses import dataclass, field, replace

import numpy as np

from drake_tt.control.closed_loop import ClosedLoopResult, run_closed_loop
from drake_tt.core.params import Params
from drake_tt.planning.arm_program import SOLVED as ARM_SOLVED
from drake_tt.planning.arm_program import UNREACHABLE as ARM_UNREACHABLE
from drake_tt.planning.arm_program import ArmOptions, ArmPlan, plan_arm
from drake_tt.planning.ball_program import (
    NEAREST_FEASIBLE,
    SOLVED,
    BallPlan,
    BallRequest,
    PlannerOptions,
    plan_ball,
)
from drake_tt.robot.cell import RobotCell, load_cell
from drake_tt.robot.scene import ArmKinematics


class RallyStatus(str, enum.Enum):
    """The outcome of the whole plan: ball program, arm program and closed loop."""

    SOLVED = "solved"  # every stage succeeded and the closed-loop return is legal
    NEAREST_FEASIBLE = "nearest_feasible"  # played legally, but off the requested goal
    FAILED = "failed"  # the ball program found no legal return
    UNREACHABLE = "unreachable"  # no arm configuration can play the planned hit
    ARM_FAILED = "arm_failed"  # no stroke within the arm's limits meets the hit
    CLOSED_LOOP_FAILED = "closed_loop_failed"  # the simulated stroke did not return legally
    NOT_SIMULATED = "not_simulated"  # planned, but the closed loop was not run

    def __str__(self) -> str:
        return self.value


@dataclass
class RallyPlan:
    """Ball plan, arm plan and the closed-loop run that checks them.

    ``status`` judges the whole plan; ``ok`` is ``status == SOLVED``: the ball plan is
    solved, the arm plan within limits and, in the closed loop, the arm really struck
    the ball and the return landed legally.
    """

    ball: BallPlan
    arm: ArmPlan | None = None
    closed_loop: ClosedLoopResult | None = None
    message: str = ""
    timings: dict = field(default_factory=dict)  # s, all attempts included
    retries: int = 0  # ball re-plans with a smaller hitting volume after an arm failure

    @property
    def status(self) -> RallyStatus:
        if self.ball.hit is None:
            return RallyStatus.FAILED
        if self.arm is None or self.arm.status == ARM_UNREACHABLE:
            return RallyStatus.UNREACHABLE
        if self.arm.status != ARM_SOLVED:
            return RallyStatus.ARM_FAILED
        if self.closed_loop is None:
            return RallyStatus.NOT_SIMULATED
        if not self.closed_loop.legal:
            return RallyStatus.CLOSED_LOOP_FAILED
        if self.ball.status == NEAREST_FEASIBLE:
            return RallyStatus.NEAREST_FEASIBLE
        return RallyStatus.SOLVED if self.ball.status == SOLVED else RallyStatus.FAILED

    @property
    def ok(self) -> bool:
        return self.status == RallyStatus.SOLVED


def plan_rally(
    request: BallRequest,
    params: Params | None = None,
    cell: RobotCell | str | None = None,
    options: PlannerOptions | None = None,
    arm_options: ArmOptions | None = None,
    kinematics: ArmKinematics | None = None,
    q_start: np.ndarray | None = None,
    closed_loop: bool = True,
) -> RallyPlan:
    """Plans the hit, the stroke, and checks both in the closed-loop simulation.

    ``params``: the physical parameters (default: the defaults); ``cell``: the robot cell
    (a :class:`RobotCell`, or a name or file; default ``kr6``) — or ``kinematics``, the
    cell's plant already built (reused across calls; its cell is then the cell);
    ``options``: the ball program's settings (default: the cell's bounds).

    A ball the arm cannot reach is reported, not attempted. When the arm cannot play the
    planned hit, the ball is re-planned with the hit kept away from the edges of the
    arm's reach (the cell's ``retry_volumes``); a stroke still outside the arm's limits is
    reported and not simulated."""
    params = Params() if params is None else params
    if kinematics is None:
        kinematics = ArmKinematics(load_cell(cell) if isinstance(cell, str) else cell)
    elif cell is not None:
        raise ValueError("cell and kinematics: give one (kinematics carries its cell)")
    options = options or PlannerOptions.for_cell(kinematics.cell)
    ball = plan_ball(request, params, options=options)
    rally = RallyPlan(ball=ball, timings={"ball": ball.solve_time_s, "arm": 0.0})
    if ball.hit is None:
        rally.message = ball.message
        return rally
    arm = plan_arm(ball.hit, kinematics, q_start, arm_options, params=params)
    rally.arm = arm
    rally.timings["arm"] += arm.solve_time_s
    for volume in kinematics.cell.retries():
        if arm.status == ARM_SOLVED:
            break
        retry = plan_ball(request, params, options=replace(options, workspace=volume))
        rally.timings["ball"] += retry.solve_time_s
        if retry.status != SOLVED:
            continue
        retry_arm = plan_arm(retry.hit, kinematics, q_start, arm_options, params=params)
        rally.timings["arm"] += retry_arm.solve_time_s
        rally.retries += 1
        ball, arm = rally.ball, rally.arm = retry, retry_arm
    if arm.status != ARM_SOLVED:
        rally.message = arm.message
        return rally
    if closed_loop:
        started = time.perf_counter()
        rally.closed_loop = run_closed_loop(ball, arm, params, cell=kinematics.cell)
        rally.timings["closed_loop"] = time.perf_counter() - started
        loop = rally.closed_loop
        rally.message = (
            ball.message if loop.legal else f"in the closed-loop simulation {loop.reason}"
        )
    return rally
