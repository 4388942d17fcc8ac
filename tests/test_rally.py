"""Rallies between two robots: the rules called from the ball's events, the two-robot
world from model directives (the far robot a mirror of the near one), the ball simulator
with two rackets, and one real rally played through — its ball never reset."""

import math
from pathlib import Path

import numpy as np
import pytest
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder

from drake_tt.control.match import TargetStrategy, rally
from drake_tt.control.player import PlayerConfig
from drake_tt.core.params import Params, TableGeometry
from drake_tt.robot.cell import CellError, load_cell
from drake_tt.robot.scene import ArmKinematics
from drake_tt.robot.world import (
    add_world,
    load_scenario,
    point_in_world,
    scenario_for_cells,
    to_side,
)
from drake_tt.sim.ball_system import BallSimulator
from drake_tt.sim.events import EventKind, contact_event
from drake_tt.sim.racket import ConstantVelocityRacket, RacketState
from drake_tt.sim.rules import FAR, NEAR, Fault, RallyEnd, call_rally
from drake_tt.sim.simulator import simulate_ball

GEOMETRY = TableGeometry()
ZERO = np.zeros(3)


def _event(kind, x, y=0.0, z=0.02, racket=None, t=None):
    e = contact_event(kind, 0.0 if t is None else t, [x, y, z], ZERO, ZERO, ZERO, ZERO)
    return e if racket is None else type(e)(**{**e.__dict__, "racket": racket})


def _detail(e, detail):
    return type(e)(**{**e.__dict__, "detail": detail})


def _timed(*events):
    """The events at increasing times."""
    return [type(e)(**{**e.__dict__, "time": 0.1 * (i + 1)}) for i, e in enumerate(events)]


TABLE, RACKET, NET, FLOOR, REST = (EventKind.TABLE, EventKind.RACKET, EventKind.NET,
                                   EventKind.FLOOR, EventKind.REST)  # fmt: skip
# A serve from the far end, returned by the near robot, returned by the far robot.
SERVE = [_event(TABLE, 0.6), _event(TABLE, -0.7)]
NEAR_SHOT = [_event(RACKET, -1.6, z=0.2, racket=NEAR), _event(TABLE, 0.8)]
FAR_SHOT = [_event(RACKET, 1.6, z=0.2, racket=FAR), _event(TABLE, -0.8)]


def test_a_clean_rally_counts_its_shots_and_stops_at_max_shots():
    events = _timed(*SERVE, *NEAR_SHOT, *FAR_SHOT, *NEAR_SHOT)
    call = call_rally(events, GEOMETRY)
    assert call.end is RallyEnd.UNDECIDED and len(call.shots) == 3
    assert [s.hitter for s in call.shots] == [NEAR, FAR, NEAR]
    assert all(s.legal for s in call.shots)
    stopped = call_rally(events, GEOMETRY, max_shots=2)
    assert stopped.end is RallyEnd.MAX_SHOTS and len(stopped.shots) == 2 and stopped.fault is None


@pytest.mark.parametrize(
    "tail, fault, by",
    [
        ([_event(RACKET, -1.6, racket=NEAR), _event(NET, 0.0, z=0.1)], Fault.NET, NEAR),
        ([_event(RACKET, -1.6, racket=NEAR), _event(FLOOR, 2.0, z=-0.74)], Fault.OUT, NEAR),
        # Off the surface: the side of the table top.
        ([_event(RACKET, -1.6, racket=NEAR), _event(TABLE, 1.0, y=0.78)], Fault.OUT, NEAR),
        ([_event(RACKET, -1.6, racket=NEAR), _event(TABLE, -0.3)], Fault.WRONG_SIDE, NEAR),
        ([_event(TABLE, -1.2)], Fault.SECOND_BOUNCE, NEAR),
        ([_event(FLOOR, -2.0, z=-0.74)], Fault.MISS, NEAR),
        ([_event(REST, -0.9)], Fault.MISS, NEAR),
        ([_event(RACKET, -1.6, racket=NEAR), _event(RACKET, -1.5, racket=NEAR)],
         Fault.DOUBLE_HIT, NEAR),
        ([_event(RACKET, -1.6, racket=NEAR), _event(RACKET, 0.5, racket=FAR)], Fault.VOLLEY, FAR),
        # The receiver let the ball come back into the net after its bounce: its miss.
        ([_event(NET, 0.0, z=0.1)], Fault.MISS, NEAR),
        # After the receiver's bounce any table contact is the second, even off the top.
        ([_detail(_event(TABLE, -1.38, z=-0.01), "side")], Fault.SECOND_BOUNCE, NEAR),
        ([_event(RACKET, -1.6, racket=NEAR), _detail(_event(TABLE, 0.5, z=-0.05), "underside")],
         Fault.OUT, NEAR),
    ],
    ids=["net", "out-floor", "out-side", "wrong-side", "second-bounce", "miss", "rest",
         "double-hit", "volley", "net-after-the-bounce", "off-the-surface-after-the-bounce",
         "underside"],
)  # fmt: skip
def test_each_fault_ends_the_rally_and_names_who_made_it(tail, fault, by):
    call = call_rally(_timed(*SERVE, *tail), GEOMETRY)
    assert call.end is RallyEnd.FAULT
    assert (call.fault, call.fault_by) == (fault, by), call.reason
    assert call.reason
    if fault in (Fault.NET, Fault.OUT, Fault.WRONG_SIDE):
        assert call.shots[-1].legal is False  # the striker's shot is the fault


def test_serve_faults_are_the_servers():
    struck = call_rally(_timed(_event(RACKET, 1.5, racket=FAR)), GEOMETRY)
    assert (struck.fault, struck.fault_by) == (Fault.DOUBLE_HIT, FAR)
    floor = call_rally(_timed(_event(FLOOR, -2.0, z=-0.74)), GEOMETRY)
    assert (floor.fault, floor.fault_by) == (Fault.OUT, FAR)


def test_an_edge_ball_is_good():
    """The top edges are part of the playing surface (the ball's centre is then beyond
    the top's footprint)."""
    edge = _detail(_event(TABLE, 1.38, z=0.01), "edge")
    call = call_rally(_timed(*SERVE, _event(RACKET, -1.6, racket=NEAR), edge), GEOMETRY)
    assert call.end is RallyEnd.UNDECIDED and call.shots[0].legal


def test_a_serve_must_bounce_first_on_the_servers_half():
    call = call_rally(_timed(_event(TABLE, -0.6)), GEOMETRY)
    assert (call.fault, call.fault_by) == (Fault.SERVE, FAR)
    # A launcher ball has no such bounce: the same event is its landing.
    launcher = call_rally(_timed(_event(TABLE, -0.6)), GEOMETRY, serve=False)
    assert launcher.end is RallyEnd.UNDECIDED


def test_the_ball_frame_of_the_far_end_is_a_symmetry_of_the_flight():
    """The far robot plays in W turned half a turn about z: a ball's path mirrored is
    the mirrored ball's path (table, net, drag and the Magnus force are symmetric)."""
    params = Params()
    state = np.array([1.2, 0.15, 0.3, -4.5, 0.4, 1.5, 20.0, -60.0, 15.0])
    run = simulate_ball(state, params, duration=1.0)
    mirrored = simulate_ball(to_side(state, "far"), params, duration=1.0)
    assert [e.kind for e in run.events] == [e.kind for e in mirrored.events]
    assert np.allclose(to_side(to_side(state, "far"), "far"), state)
    # A point of the far robot's frame goes to W as a state's position does.
    assert np.allclose(point_in_world(state[0:3], "far"), to_side(state, "far")[0:3])
    assert np.allclose(point_in_world(state[0:2], "far"), to_side(state, "far")[0:2])
    assert np.allclose(point_in_world(state[0:3], "near"), state[0:3])
    for a, b in zip(run.state[::50], mirrored.state[::50], strict=True):
        assert np.allclose(to_side(a, "far"), b, atol=1e-6)


def test_the_shipped_scenario_is_two_rail_cells_mirrored():
    scenario = load_scenario()
    assert [(r.cell, r.end) for r in scenario.robots] == [("kr6_rail", "near"), ("kr6_rail", "far")]
    worlds = []
    for s in (scenario, scenario_for_cells("kr6_rail", "kr6_rail")):
        worlds.append(add_world(DiagramBuilder(), s))
    cell = load_cell("kr6_rail")
    own = ArmKinematics(cell)
    q_home = own.home.copy()
    q_home[0] = 0.4  # the carriage off centre: the far one moves the other way in W
    X_own = own.racket_pose(q_home)
    for world in worlds:
        plant = world.plant
        context = plant.CreateDefaultContext()
        q = plant.GetPositions(context)
        for robot in world.robots:
            q[robot.position_indices] = q_home
        plant.SetPositions(context, q)
        near, far = world.robots
        X_near = near.racket_frame.CalcPoseInWorld(context)
        X_far = far.racket_frame.CalcPoseInWorld(context)
        # The near robot is its cell's own; the far one the same, turned half a turn.
        assert np.allclose(X_near.GetAsMatrix4(), X_own.GetAsMatrix4(), atol=1e-9)
        turn = RigidTransform(RotationMatrix.MakeZRotation(math.pi), ZERO)
        assert np.allclose((turn @ X_own).GetAsMatrix4(), X_far.GetAsMatrix4(), atol=1e-9)
        assert X_far.translation()[0] > 1.3 and X_near.translation()[0] < -1.3


def test_a_scenario_whose_robot_stands_off_its_cell_is_refused_in_one_line(tmp_path):
    text = load_scenario().source
    moved = (
        open(text)
        .read()
        .replace("translation: [2.2, 0.0, -0.25]", "translation: [2.0, 0.0, -0.25]")
    )
    path = tmp_path / "moved.yaml"
    path.write_text(moved)
    with pytest.raises(
        CellError, match=r"robot b's base stands at .* its cell .* puts it at"
    ) as err:
        add_world(DiagramBuilder(), load_scenario(str(path)))
    assert "\n" not in str(err.value)
    # A racket model other than the cell's (the planner plans with the cell's own).
    other = tmp_path / "other_racket.urdf"
    other.write_text((Path(load_cell("kr6_rail").model_path("racket.urdf"))).read_text())
    swapped = (
        open(text)
        .read()
        .replace(
            '{name: b_racket, file: "package://drake_tt_models/racket.urdf"}',
            f'{{name: b_racket, file: "file://{other}"}}',
        )
    )
    path = tmp_path / "swapped.yaml"
    path.write_text(swapped)
    with pytest.raises(CellError, match="robot b's racket is other_racket.urdf in the directives"):
        add_world(DiagramBuilder(), load_scenario(str(path)))
    twice = tmp_path / "twice.yaml"
    twice.write_text(open(text).read().replace("end: far", "end: near"))
    with pytest.raises(CellError, match="one near and one far"):
        load_scenario(str(twice))
    one = tmp_path / "one.yaml"
    one.write_text("robots:\n  - {name: a, cell: kr6, end: near}\ndirectives: []\n")
    with pytest.raises(CellError, match="robots must list 2 robots, got 1"):
        load_scenario(str(one))


def _two_racket_run(near_z: float):
    params = Params()
    builder = DiagramBuilder()
    ball = builder.AddSystem(BallSimulator(params, rackets=2))
    face_near = RotationMatrix.MakeYRotation(math.pi / 2).matrix()  # normal +x
    face_far = RotationMatrix.MakeYRotation(-math.pi / 2).matrix()  # normal −x
    for i, (p, R) in enumerate((([-1.0, 0, near_z], face_near), ([1.0, 0, 0.3], face_far))):
        source = builder.AddSystem(ConstantVelocityRacket(RacketState(np.array(p), R)))
        builder.Connect(source.get_output_port(), ball.get_racket_input_port(i))
    simulator = Simulator(builder.Build())
    context = ball.GetMyMutableContextFromRoot(simulator.get_mutable_context())
    ball.set_ball_state(context, [0.0, 0.0, 0.3, 15.0, 0.0, 0.33, 0.0, 0.0, 0.0])
    simulator.get_mutable_context().SetAccuracy(1e-6)
    simulator.get_mutable_integrator().set_maximum_step_size(1e-3)
    simulator.AdvanceTo(0.6)
    return [e for e in ball.events(context) if e.kind == EventKind.RACKET]


def test_the_ball_simulator_names_the_racket_that_struck():
    """Two still rackets facing each other: a ball sent to the far one is struck by
    racket 1, and its return (aimed at by placing the near racket where it crosses
    x = −1) by racket 0."""
    first = _two_racket_run(near_z=5.0)  # the near racket out of the way
    assert [e.racket for e in first] == [1] and first[0].position[0] > 0.9
    hit = first[0]
    back = simulate_ball(np.concatenate([hit.position, hit.velocity_after, hit.spin_after]),
                         Params(), duration=0.5)  # fmt: skip
    k = int(np.argmax(back.position[:, 0] < -1.0))
    hits = _two_racket_run(near_z=float(back.position[k, 2]))
    assert [e.racket for e in hits][:2] == [1, 0]
    assert hits[1].position[0] < -0.9


def _tracks_of(state: np.ndarray, until: float):
    """A ball flown alone (no racket) before a camera and the tracking estimator: the
    tracks it started (track, time) and the ball's events."""
    from drake_tt.perception.camera import BallCamera, CameraConfig
    from drake_tt.perception.tracking import TrackingEstimator

    params = Params()
    builder = DiagramBuilder()
    ball = builder.AddSystem(BallSimulator(params))
    camera_config = CameraConfig(seed=3)
    camera = builder.AddSystem(BallCamera(camera_config))
    estimator = builder.AddSystem(TrackingEstimator(params, camera_config))
    builder.Connect(ball.get_output_port(), camera.GetInputPort("ball_state"))
    builder.Connect(camera.GetOutputPort("detection"), estimator.GetInputPort("detection"))
    simulator = Simulator(builder.Build())
    root = simulator.get_mutable_context()
    ball.set_ball_state(ball.GetMyMutableContextFromRoot(root), state)
    root.SetAccuracy(1e-6)
    simulator.AdvanceTo(until)
    starts = estimator.starts(estimator.GetMyContextFromRoot(root))
    estimate = estimator.GetOutputPort("estimate").Eval(estimator.GetMyContextFromRoot(root))
    return starts, ball.events(ball.GetMyContextFromRoot(root)), np.asarray(estimate)


def test_the_tracking_estimator_starts_again_after_a_serves_far_bounce():
    """A serve bounces on the server's half first: the track that started with the ball
    is given up just after that bounce (the planner plans for a first bounce on its own
    half), and no other track starts while the ball keeps coming."""
    from drake_tt.evaluation.real_shots import load_shots

    serve = next(s for s in load_shots("serves") if s.id == 2354)
    starts, events, estimate = _tracks_of(serve.state, 0.55)
    far = next(e for e in events if e.kind == EventKind.TABLE)
    assert far.position[0] > 0.0
    assert [k for k, _ in starts] == [1, 2]
    assert starts[0][1] < far.time < starts[1][1] < far.time + 0.03
    assert estimate[19] == 0.0 and estimate[20] >= 10  # tracking, not yet past a bounce


def test_the_tracking_estimator_starts_a_track_for_each_incoming_ball():
    """A ball going away from the robot is not followed; one coming towards it is, from
    its first frames."""
    away = np.array([-1.5, 0.0, 0.3, 5.0, 0.0, 1.0, 0.0, 0.0, 0.0])
    starts, _, estimate = _tracks_of(away, 0.3)
    assert starts == [] and estimate[20] == 0
    coming = np.array([1.3, 0.0, 0.3, -5.0, 0.0, 1.0, 0.0, 0.0, 0.0])
    starts, _, estimate = _tracks_of(coming, 0.3)
    assert [k for k, _ in starts] == [1] and starts[0][1] < 0.06 and estimate[20] > 20


# -- one real rally -----------------------------------------------------------------


@pytest.fixture(scope="module")
def played():
    """A launcher ball, both robots with the shipped cell, aiming at the other half's
    middle; a fixed compute budget makes it reproducible."""
    ball = np.array([1.2, 0.1, 0.3, -4.5, 0.0, 1.5, 0.0, -60.0, 0.0])
    result = rally(
        ball, serve=False, config=PlayerConfig(compute_s=0.02),
        strategy=TargetStrategy.CENTER, max_shots=3,
    )  # fmt: skip
    return ball, result


def test_a_rally_is_played_through_and_each_return_is_the_others_ball(played):
    _, result = played
    assert result.call.end is RallyEnd.MAX_SHOTS, result.call.reason
    assert [s.hitter for s in result.shots] == [NEAR, FAR, NEAR]
    for shot in result.shots:
        # Struck by its own racket, at its own end; landed on the other half, near its aim.
        assert shot.hit.racket == shot.hitter
        assert (shot.hit.position[0] > 0) == (shot.hitter == FAR)
        assert shot.legal and (shot.landing.position[0] > 0) == (shot.hitter == NEAR)
        assert shot.landing_error_m < 0.25
        # The plan's landing and its re-plans' are in W, as the landing is.
        assert np.linalg.norm(shot.planned_landing - shot.landing.position[0:2]) < 0.25
        last = [p for p in shot.replans if p.landing is not None][-1]
        assert np.linalg.norm(last.landing - shot.landing.position[0:2]) < 0.3
        assert shot.net_clearance_m > 0.0 and shot.edge_margin_m > 0.0
        # The actual racket (the world plant's) met the ball where the event says.
        gap = np.linalg.norm(shot.racket_position - shot.hit.position)
        assert gap < load_cell("kr6_rail").max_racket_speed * 0.01 + Params().racket.radius
        assert shot.replans and shot.track_started < shot.hit.time


def test_the_rallys_ball_is_never_reset(played):
    """One ball from start to end: its state is continuous between samples, and its
    velocity jumps only at its events (the hits and bounces)."""
    start, result = played
    run = result.ball
    assert np.allclose(run.state[0], start)
    dt = np.diff(run.time)
    step = np.linalg.norm(np.diff(run.position, axis=0), axis=1)
    assert np.all(step <= 20.0 * dt + 1e-9)  # never faster than 20 m/s, no jump
    jumps = np.linalg.norm(np.diff(run.velocity, axis=0), axis=1)
    at_events = np.zeros(len(dt), dtype=bool)
    for e in run.events:
        at_events |= (run.time[:-1] <= e.time + 1e-9) & (run.time[1:] >= e.time - 1e-9)
    # Between events gravity and drag change v by at most ~25 m/s² × dt.
    assert np.all(jumps[~at_events] <= 25.0 * dt[~at_events] + 1e-6)
    assert np.all(jumps[at_events] > 0.5)  # the hits and bounces: real changes
    assert len(run.events) >= 2 * len(result.shots) + 1


# -- the command ----------------------------------------------------------------------


@pytest.mark.parametrize(
    "args, words",
    [
        (["--max-shots", "0"], "--max-shots 0 is outside [1, 1000]"),
        (["--serve", "soon"], "--serve 'soon': must be N|random|launcher"),
        (["--serve", "99999"], "--serve 99999: no serve towards the near robot"),
        (["--target-strategy", "fixed"], "--target-strategy fixed: give --target"),
        (["--target", "0.8,0"], "--target: only with --target-strategy fixed"),
        (["--no-robust"], "--target-strategy center: the choice needs the robust margins"),
        (["--cells", "kr6_rail"], "--cells 'kr6_rail': must be two cells"),
        (["--cells", "kr6,kr6", "--scenario", "rally_kr6_rail"], "--cells: not with --scenario"),
        (["--scenario", "nowhere"], "no scenario named 'nowhere'"),
        (["--noise-mm", "-1"], "--noise-mm -1 is outside"),
        (["--seed", "-3"], "--seed -3 is outside [0, 2^32 - 1]"),
        (["--plot", "figure.txt"], "--plot 'figure.txt': the file's extension"),
    ],
)
def test_bad_rally_input_is_one_line_and_exit_2(args, words, capsys):
    from drake_tt.app.cli import main

    assert main(["rally", *args]) == 2
    err = capsys.readouterr().err.strip()
    assert words in err and len(err.splitlines()) == 1, err


def test_the_rally_command_writes_its_json_replay_and_figure(tmp_path, capsys):
    import json

    from jsonschema import Draft202012Validator

    from drake_tt.app.cli import main

    out = tmp_path / "rally.json"
    code = main([
        "rally", "--serve", "launcher", "--max-shots", "1", "--compute-ms", "20",
        "--json", str(out), "--plot", str(tmp_path / "rally.png"),
        "--html", str(tmp_path / "rally.html"), "--no-progress",
    ])  # fmt: skip
    printed = capsys.readouterr().out
    document = json.loads(out.read_text())
    schema = json.loads(
        (Path(__file__).resolve().parent.parent / "docs/schema/rally.schema.json").read_text()
    )
    Draft202012Validator(schema).validate(document)
    assert code == (0 if document["end"] == "max_shots" else 1)
    assert document["serve"]["kind"] == "launcher" and document["robots"][1]["end"] == "far"
    assert (tmp_path / "rally.png").stat().st_size > 10_000
    assert "meshcat" in (tmp_path / "rally.html").read_text()[:5000].lower()
    assert "shots landed" in printed and "real time" in printed


def test_only_serves_legal_under_the_model_start_a_rally():
    """Serves 2300 and 2205 are not legal when flown alone in the model: a random serve
    and the rally benchmark's sample skip such serves."""
    from drake_tt.app.rally_cmd import _serve
    from drake_tt.evaluation.rallies import RallyRunConfig, is_legal_serve, legal_serves
    from drake_tt.evaluation.real_shots import load_shots

    by_id = {s.id: s for s in load_shots("serves")}
    params = Params()
    assert not is_legal_serve(by_id[2300].state, params)
    assert is_legal_serve(by_id[2354].state, params)
    assert not is_legal_serve(by_id[2205].state, params)
    state, is_serve, serve_id = _serve("random", 1)  # seed 1 draws 2205 first, then 1089
    assert is_serve and serve_id == 1089 and is_legal_serve(state, params)
    kept, info = legal_serves(RallyRunConfig(out="unused", rallies=4, seed=1))
    assert len(kept) == 4 and all(is_legal_serve(s.state, params) for s in kept)
    assert kept[0].id == 1089 and 2205 not in [s.id for s in kept]
    assert info["tried"] == 4 + sum(info["not_legal"].values())
