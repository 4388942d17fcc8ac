"""A ball that starts touching something: the floor, the racket blade, or at rest on the
table. Each contact is resolved at t = 0 (or the start refused), never passed through."""

import contextlib
import io

import numpy as np
import pytest

from drake_tt.app.cli import main
from drake_tt.core.physics import frame_from_normal
from drake_tt.sim.incoming import InfeasibleRequest, predict_incoming
from drake_tt.sim.simulator import (
    MAX_BALL_SPEED,
    RacketState,
    check_magnitude,
    simulate_ball,
    validate_sampling,
)


def state(p, v, w=(0.0, 0.0, 0.0)):
    return np.concatenate([p, v, w]).astype(float)


def run_cli(args):
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(args)
    return code, out.getvalue(), err.getvalue()


def floor_z(params):
    return params.geometry.floor_height + params.ball.radius


# -- the floor ----------------------------------------------------------------------------


@pytest.mark.parametrize("velocity", [[0, 0, 0], [1.0, 0, 0], [0.5, -0.3, -2.0]])
def test_ball_starting_on_the_floor_ends_there_at_once(params, velocity):
    """At rest on the floor, rolling along it or moving into it: the ball has reached the
    floor, so the run ends by a floor event at t = 0 instead of falling through."""
    run = simulate_ball(state([1.0, 0.0, floor_z(params)], velocity), params, 2.0)
    assert run.end == "floor"
    assert [e.kind for e in run.events] == ["floor"]
    assert run.events[0].time == 0.0
    assert run.time[-1] == 0.0
    assert run.position[:, 2].min() >= floor_z(params) - 1e-12


def test_ball_leaving_the_floor_flies_and_comes_back_down(vacuum):
    v_up = 2.0
    run = simulate_ball(state([1.0, 0.0, floor_z(vacuum)], [0, 0, v_up]), vacuum, 2.0)
    assert run.end == "floor"
    assert run.events[-1].time == pytest.approx(2 * v_up / vacuum.gravity, abs=1e-6)
    assert run.position[:, 2].min() >= floor_z(vacuum) - 1e-6


def test_cli_ball_on_the_floor_ends_by_floor():
    code, out, err = run_cli(["simulate", "--position", "1,0,-0.74", "--velocity", "0,0,0"])
    assert code == 0, err
    assert "ended by floor" in out and "simulated 0.000 s" in out


def test_ended_ball_stays_put_when_the_diagram_runs_on(params):
    """A diagram that advances past the end (as the player's and the arm's loops may)
    keeps the ball where the run ended, and collect_ball_run reports that end."""
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import LogVectorOutput

    from drake_tt.sim.simulator import BallSimulator, collect_ball_run

    builder = DiagramBuilder()
    ball = builder.AddSystem(BallSimulator(params))
    logger = LogVectorOutput(ball.get_output_port(), builder, publish_period=1e-3)
    simulator = Simulator(builder.Build())
    start = state([1.0, 0.0, floor_z(params)], [1.0, 0, 0])
    ball.set_ball_state(ball.GetMyMutableContextFromRoot(simulator.get_mutable_context()), start)
    simulator.Initialize()
    status = simulator.AdvanceTo(0.5)
    run = collect_ball_run(simulator, ball, logger, status, 0.0)
    assert run.end == "floor" and len(run.events) == 1
    np.testing.assert_array_equal(run.state[-1], start)
    assert run.position[:, 2].min() == floor_z(params)


# -- the racket blade -----------------------------------------------------------------------


def blade(position, normal=(1.0, 0.0, 0.0), velocity=(0.0, 0.0, 0.0)):
    return RacketState(
        position=np.array(position, dtype=float),
        rotation=frame_from_normal(np.array(normal, dtype=float)),
        velocity=np.array(velocity, dtype=float),
    )


@pytest.mark.parametrize("offset", [0.0, 0.005, 0.0199])
def test_ball_starting_inside_the_blade_is_refused(params, offset):
    racket = blade([-1.0 - offset, 0.0, 0.3])
    with pytest.raises(ValueError, match=r"racket: .*inside the ball.*at least 20 mm"):
        simulate_ball(state([-1.0, 0.0, 0.3], [-3.0, 0, 0]), params, 0.5, racket=racket)


def test_ball_starting_on_the_blade_moving_into_it_bounces_at_once(params):
    r = params.ball.radius
    racket = blade([-1.0 - r, 0.0, 0.3])
    run = simulate_ball(state([-1.0, 0.0, 0.3], [-3.0, 0, 0]), params, 0.05, racket=racket)
    hit = run.events[0]
    assert hit.kind == "racket" and hit.time == 0.0 and hit.detail == "front"
    assert hit.velocity_after[0] > 0.0
    assert run.position[:, 0].min() >= -1.0 - 1e-9  # never on the far side of the blade


def test_ball_starting_on_the_blade_moving_away_is_not_hit(params):
    r = params.ball.radius
    racket = blade([-1.0 - r, 0.0, 0.3])
    run = simulate_ball(state([-1.0, 0.0, 0.3], [3.0, 0, 0]), params, 0.05, racket=racket)
    assert run.events_of("racket") == []


def test_cli_ball_inside_the_blade_is_one_line():
    code, out, err = run_cli(
        [
            "simulate", "--position", "-1,0,0.3", "--velocity", "-3,0,0",
            "--racket-position", "-1.005,0,0.3", "--racket-normal", "1,0,0",
        ]
    )  # fmt: skip
    lines = err.strip().splitlines()
    assert code == 2 and len(lines) == 1, err
    assert "--racket-position: at t = 0 the blade is 5.0 mm" in lines[0]
    assert "20 mm" in lines[0] and "Traceback" not in err


# -- at rest on the table -------------------------------------------------------------------


def test_ball_at_rest_on_the_table_ends_the_run_by_rest(params):
    run = simulate_ball(state([1.0, 0.0, params.ball.radius], [0, 0, 0]), params, 2.0)
    assert [e.kind for e in run.events] == ["roll", "rest"]
    assert run.end == "rest"
    assert run.time[-1] == 0.0


def test_cli_ball_at_rest_on_the_table_ends_by_rest():
    code, out, err = run_cli(["simulate", "--position", "1,0,0.02", "--velocity", "0,0,0"])
    assert code == 0, err
    assert "ended by rest" in out


# -- messages ------------------------------------------------------------------------------


def test_ball_that_does_not_move_is_not_said_to_move_away(params):
    with pytest.raises(InfeasibleRequest) as err:
        predict_incoming(state([1.0, 0.0, 0.3], [0, 0, 0]), params)
    message = str(err.value)
    assert "moves away" not in message
    assert "does not move" in message


def test_ball_moving_sideways_does_not_come_towards_the_robot(params):
    with pytest.raises(InfeasibleRequest, match="does not come towards the robot"):
        predict_incoming(state([1.0, 0.0, 0.3], [0, 2.0, 1.0]), params)


def test_ball_moving_away_still_says_so(params):
    with pytest.raises(InfeasibleRequest, match=r"moves away from the robot \(velocity x = \+1"):
        predict_incoming(state([1.0, 0.0, 0.3], [1.0, 0, 1.0]), params)


def test_huge_magnitudes_are_printed_compactly():
    with pytest.raises(ValueError) as err:
        check_magnitude([1e308, 0.0, 0.0], MAX_BALL_SPEED, "ball speed", "m/s")
    message = str(err.value)
    assert "1e+308" in message and len(message) < 80, message
    assert not any(len(word) > 12 for word in message.split())


def test_huge_speed_on_the_cli_is_one_short_line():
    code, out, err = run_cli(["simulate", "--position", "1,0,0.3", "--velocity", "1e308,0,0"])
    lines = err.strip().splitlines()
    assert code == 2 and len(lines) == 1 and "--velocity" in lines[0]
    assert len(lines[0]) < 200 and "1e+308" in lines[0], lines[0]


@pytest.mark.parametrize("duration, rate", [(1e300, 1000.0), (1.0, 1e308)])
def test_huge_sample_counts_are_printed_compactly(params, duration, rate):
    with pytest.raises(ValueError) as err:
        validate_sampling(duration, rate)
    message = str(err.value)
    assert "samples" in message and len(message) < 120, message
    assert not any(len(word) > 12 for word in message.split())


def test_ball_inside_the_blade_in_any_diagram_is_an_error(params):
    """Built without simulate_ball's checks, the system still refuses to start a ball
    inside the blade rather than let it pass through."""
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder

    from drake_tt.sim.simulator import BallSimulator, ConstantVelocityRacket, SimulationError

    builder = DiagramBuilder()
    ball = builder.AddSystem(BallSimulator(params))
    source = builder.AddSystem(ConstantVelocityRacket(blade([-1.005, 0.0, 0.3])))
    builder.Connect(source.get_output_port(), ball.get_racket_input_port())
    simulator = Simulator(builder.Build())
    context = ball.GetMyMutableContextFromRoot(simulator.get_mutable_context())
    ball.set_ball_state(context, state([-1.0, 0.0, 0.3], [-3.0, 0, 0]))
    with pytest.raises(SimulationError, match="5.0 mm from the blade, inside it"):
        simulator.Initialize()
