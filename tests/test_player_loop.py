"""The player loop's run and its command: a lob that lands late is still judged, the
camera's seed is checked, the estimator's cost per frame does not grow with the run, the
command's JSON is held to its schema, and ``--plot`` writes its figure."""

import copy
import json
import time

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from drake_tt.app.cli import main
from drake_tt.control.player import PlayerConfig, play
from drake_tt.core.params import Params
from drake_tt.perception.camera import BallCamera, CameraConfig, CameraConfigError
from drake_tt.perception.estimator import BallEstimator
from drake_tt.planning.ball_program import BallRequest

BALL = ["--position", "1.2,0.1,0.3", "--velocity", "-4.5,0,1.5"]
LOB_STATE = np.array([1.2, 0.1, 0.3, -4.5, 0.0, 1.5, 0.0, 0.0, 0.0])


def test_a_lob_landing_late_is_played_until_its_planned_landing():
    """Asked for 2 s of flight, the planner's best lob lands ~1.8 s after a hit at
    ~0.88 s: 2.7 s into the run, after the loop's former fixed 2.5 s end."""
    camera = CameraConfig(noise_m=0.0, dropout=0.0)
    request = BallRequest(LOB_STATE, np.array([0.9, -0.3]), 2.0)
    result = play(request, Params(), camera=camera, config=PlayerConfig(compute_s=0.02))
    assert result.hit is not None and result.landing is not None, result.message
    assert result.landing.time > 2.5
    assert result.ok, result.message
    # Bounded: the run stops soon after the landing, or when the ball's run ends.
    assert result.ball.time[-1] < result.landing.time + 1.0


def test_play_refuses_a_negative_seed_in_one_line(capsys):
    code = main(["play", *BALL, "--target", "0.9,-0.3", "--time", "0.45", "--seed", "-1"])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1, err
    assert "--seed -1" in err and "[0, " in err
    with pytest.raises(CameraConfigError, match=r"seed -1 is outside \[0, "):
        CameraConfig(seed=-1)


def _estimator_run(rate_hz: float, end: float):
    """Camera and estimator alone on a ball held still; (wall time per frame, run)."""
    config = CameraConfig(rate_hz=rate_hz, noise_m=0.0, latency_s=0.0, dropout=0.0)
    builder = DiagramBuilder()
    truth = np.array([0.3, -0.2, 0.5, 0, 0, 0, 0, 0, 0.0])
    source = builder.AddSystem(ConstantVectorSource(truth))
    camera = builder.AddSystem(BallCamera(config))
    estimator = builder.AddSystem(BallEstimator(Params(), config))
    builder.Connect(source.get_output_port(), camera.GetInputPort("ball_state"))
    builder.Connect(camera.GetOutputPort("detection"), estimator.GetInputPort("detection"))
    simulator = Simulator(builder.Build())
    started = time.perf_counter()
    simulator.AdvanceTo(end)
    per_frame = (time.perf_counter() - started) / (end * rate_hz)
    return per_frame, simulator, camera, estimator


def test_the_cost_of_a_frame_does_not_grow_with_the_run():
    """At 2000 Hz a run 5 times longer costs the same per frame (measured 0.79 and
    0.76 ms; when the camera's and the estimator's records were copied whole every
    frame, 16.5 and 50 ms)."""
    short, *_ = _estimator_run(2000.0, 0.1)
    long, simulator, camera, estimator = _estimator_run(2000.0, 0.5)
    assert long < 1.6 * short and long < 5e-3, (short, long)
    context = simulator.get_context()
    history = estimator.history(estimator.GetMyContextFromRoot(context))
    assert len(history) >= len(camera.captured(camera.GetMyContextFromRoot(context))) - 6


def test_a_cloned_context_keeps_its_own_records():
    """The records are shared between copies of the state for speed; a copy that goes
    its own way (here: the ball moved) must not change the original's."""
    _, simulator, camera, estimator = _estimator_run(200.0, 0.2)
    diagram, context = simulator.get_system(), simulator.get_mutable_context()
    source = next(s for s in diagram.GetSystems() if isinstance(s, ConstantVectorSource))
    truth = source.get_source_value(source.GetMyContextFromRoot(context)).get_value().copy()
    seen = len(camera.captured(camera.GetMyContextFromRoot(context)))
    used = len(estimator.history(estimator.GetMyContextFromRoot(context)))
    clone = Simulator(diagram, context.Clone())
    moved = truth + np.array([0.2, 0.3, 0.1, 0, 0, 0, 0, 0, 0])
    clone_context = clone.get_mutable_context()
    source.get_mutable_source_value(
        source.GetMyMutableContextFromRoot(clone_context)
    ).SetFromVector(moved)
    clone.AdvanceTo(0.4)
    simulator.AdvanceTo(0.4)  # the original goes on after the copy
    for c, where in ((context, truth), (clone_context, moved)):
        captured = camera.captured(camera.GetMyContextFromRoot(c))
        later = np.array([true for _, _, true in captured[seen:]])
        assert len(later) > 30 and np.allclose(later, where[0:3])
        assert len(estimator.history(estimator.GetMyContextFromRoot(c))) > used + 30


def test_the_play_json_schema_catches_a_wrong_field(tmp_path):
    """A real ``play --json`` document passes the schema (the conftest checks every
    document written through write_json); the same with one wrong field does not."""
    from tests.conftest import schema_validator

    out = tmp_path / "play.json"
    code = main(["play", *BALL, "--spin", "0,150,0", "--target", "0.9,-0.3", "--time", "0.45",
                 "--plan-once", "--json", str(out)])  # fmt: skip
    document = json.loads(out.read_text())
    assert code in (0, 1)
    validator = schema_validator("play")
    validator.validate(document)
    assert document["arm"] is not None
    wrong = []
    for path, value in [
        (("arm", "status"), "bogus"),
        (("arm", "peak_torque_fraction"), "high"),
        (("arm", "unknown_field"), 1),
        (("hit", "time"), "0.9"),
        (("replans", 0, "solve_time_s"), -1.0),
        (("replans", 0, "applied_at"), "soon"),
        (("replans", 0, "overran"), None),
        (("replan", "compute_s"), -0.02),
        (("dropped_plans",), -1),
        (("camera", "dropout"), 2.0),
        (("landing", "error_m"), -0.1),
        (("estimate", "history", 0, "std"), [0.0] * 8),
    ]:
        doc = copy.deepcopy(document)
        node = doc
        for key in path[:-1]:
            node = node[key]
        node[path[-1]] = value
        if validator.is_valid(doc):
            wrong.append(path)
    assert not wrong, f"the schema accepts a wrong {wrong}"


def test_play_plot_writes_a_png(tmp_path, capsys):
    out = tmp_path / "play.png"
    code = main(["play", *BALL, "--spin", "0,-150,0", "--target", "0.9,-0.3", "--time", "0.45",
                 "--plan-once", "--plot", str(out), "--no-progress"])  # fmt: skip
    captured = capsys.readouterr()
    assert code in (0, 1) and f"wrote figure {out}" in captured.out
    assert captured.err == ""  # --no-progress: nothing on standard error
    data = out.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 50_000
