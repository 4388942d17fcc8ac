"""Meshcat as Drake users know it: the closed loop draws itself (MeshcatVisualizer and the
ball's pose in the diagram, recorded by Meshcat), and every replay draws the planned
return as its arc, with a legend."""

import re
import shutil

import numpy as np
import pytest
from pydrake.geometry import MeshcatVisualizer
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from drake_tt.control.closed_loop import (
    BallPosePublisher,
    LiveView,
    build_closed_loop,
    run_closed_loop,
)
from drake_tt.core.params import Params
from drake_tt.evaluation.scenarios import TOPSPIN
from drake_tt.output.visualization import (
    LiveReplay,
    ReplayOptions,
    legend_html,
    planned_return_path,
    render_html,
    return_path_from_hit,
    start_meshcat,
)
from drake_tt.planning.arm_program import plan_arm
from drake_tt.planning.ball_program import plan_ball
from drake_tt.robot.scene import ArmKinematics

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")


@pytest.fixture(scope="module")
def params():
    return Params()


@pytest.fixture(scope="module")
def meshcat():
    return start_meshcat()


@pytest.fixture(scope="module")
def planned(params):
    ball = plan_ball(TOPSPIN.request(), params)
    return ball, plan_arm(ball.hit, ArmKinematics())


def test_closed_loop_diagram_has_a_meshcat_visualizer_when_asked(planned, params, meshcat):
    ball, arm = planned

    def kinds(loop):
        return {type(s) for s in loop.diagram.GetSystems()}

    plain = build_closed_loop(arm.trajectory, params)
    viewed = build_closed_loop(arm.trajectory, params, view=LiveView(meshcat))
    assert MeshcatVisualizer not in kinds(plain) and BallPosePublisher not in kinds(plain)
    assert {MeshcatVisualizer, BallPosePublisher} <= kinds(viewed)
    assert viewed.visualizer is not None and viewed.ball_view is not None


class _Recorder:
    """Stands in for a Meshcat: keeps every SetTransform."""

    def __init__(self):
        self.poses = []

    def SetTransform(self, path, X, time_in_recording=None):
        self.poses.append((path, time_in_recording, X))


def test_ball_pose_publisher_turns_the_ball_with_its_spin():
    """The published orientation is the spin integrated over time (constant spin: a turn by
    |ω| t about ω), the position the ball state's, at the frame period."""
    spin = np.array([0.0, 0.0, 30.0])  # rad/s about z
    state = np.array([0.1, -0.2, 0.3, 0, 0, 0, *spin])
    recorder = _Recorder()
    view = LiveView(recorder, publish_period=0.002, ball_path="ball")
    builder = DiagramBuilder()
    source = builder.AddSystem(ConstantVectorSource(state))
    publisher = builder.AddSystem(BallPosePublisher(view))
    builder.Connect(source.get_output_port(), publisher.get_input_port())
    simulator = Simulator(builder.Build())
    simulator.AdvanceTo(0.1)
    times = np.array([t for _, t, _ in recorder.poses])
    assert np.all(np.diff(np.unique(times)) == pytest.approx(0.002, abs=1e-9))
    assert times[-1] == pytest.approx(0.1, abs=1e-9)
    for path, t, X in recorder.poses:
        assert path == "ball"
        np.testing.assert_allclose(X.translation(), state[0:3])
        R = X.rotation().matrix()
        expected = np.arctan2(np.sin(spin[2] * t), np.cos(spin[2] * t))
        assert np.arctan2(R[1, 0], R[0, 0]) == pytest.approx(expected, abs=1e-9)


@pytest.fixture(scope="module")
def live_html(planned, params, meshcat, tmp_path_factory):
    """A closed loop drawn by its own diagram (recorded only), and its HTML."""
    ball, arm = planned
    replay = LiveReplay(meshcat, params, live=False)
    replay.draw_plan(ball)
    result = run_closed_loop(ball, arm, params, view=replay.view)
    replay.finish(result.ball)
    path = tmp_path_factory.mktemp("live") / "live.html"
    path.write_text(replay.html())
    return path, result, meshcat.get_mutable_recording(), replay.options


def test_closed_loop_with_a_view_still_lands_where_planned(live_html, planned):
    _, result, _, _ = live_html
    assert result.legal, result.reason
    assert result.landing_error_m < 0.003  # as tests/test_arm.py's closed loop


def test_live_recording_has_500_frames_per_simulated_second_and_plays_slowed(live_html):
    path, result, animation, options = live_html
    assert animation.frames_per_second() >= 500  # the recording is in simulated time
    # ... and its HTML plays it at 1 / slowdown speed.
    scale = re.search(r"mixer\.timeScale = ([0-9.e-]+)", path.read_text())
    assert scale is not None and float(scale.group(1)) == pytest.approx(1 / options.slowdown)
    assert ReplayOptions().slowdown > 1


@pytest.mark.skipif(CHROMIUM is None, reason="no chromium here (.ci/run installs Debian's)")
def test_browser_renders_the_live_recording_with_its_legend(live_html, tmp_path):
    from PIL import Image

    path, _, _, _ = live_html
    screenshot = tmp_path / "live.png"
    render_html(str(path), str(screenshot))
    pixels = np.asarray(Image.open(screenshot).convert("RGB")).astype(int)
    r, g, b = pixels[..., 0], pixels[..., 1], pixels[..., 2]
    blue = (b > 90) & (b > r + 50) & (b > g + 30)  # the table top (0.05, 0.2, 0.55)
    magenta = (r > 150) & (b > 120) & (g < 90)  # the planned return (0.85, 0.1, 0.75)
    # Measured: the table covers 1.9 %, the planned arc 46 pixels above the legend (the
    # key in the bottom-left corner, below row 600) and its swatch there 90.
    assert blue.mean() > 0.012, f"table blue covers {blue.mean():.1%} of the screenshot"
    scene, key = magenta[:600], magenta[600:, :400]
    assert scene.sum() > 25, f"only {scene.sum()} planned-return pixels in the scene"
    assert key.sum() > 40, f"only {key.sum()} planned-return pixels in the legend"


def test_planned_return_is_the_arc_through_the_knots(planned, params):
    ball, _ = planned
    path = planned_return_path(ball, params)
    knots = np.vstack([ball.knots.of(p)[1][:, 0:3] for p in ("return", "descent")])
    # Every knot is on the drawn path, which is far denser than the knots.
    for knot in knots:
        assert np.min(np.linalg.norm(path.T - knot, axis=1)) < 1e-12
    assert path.shape[1] >= 8 * len(knots)
    np.testing.assert_allclose(path[:, 0], ball.hit.ball_position, atol=1e-9)
    np.testing.assert_allclose(path[0:2, -1], ball.landing_position[0:2], atol=1e-9)
    # An arc, not the chord: its apex is well above the straight line hit -> landing.
    start, end = path[:, 0], path[:, -1]
    s = (path[0] - start[0]) / (end[0] - start[0])
    chord_z = start[2] + s * (end[2] - start[2])
    assert np.max(path[2] - chord_z) > 0.1
    # The sub-steps follow the same flight: the path from the hit's state (finer steps)
    # lands within 1 mm of the plan's landing.
    from_hit = return_path_from_hit(ball.hit, params)
    assert np.linalg.norm(from_hit[0:2, -1] - ball.landing_position[0:2]) < 1e-3


def test_legend_names_what_is_drawn(params):
    meshcat = start_meshcat()
    meshcat.Delete()
    assert "planned return" not in legend_html(meshcat)
    LiveReplay(meshcat, params)  # draws the ball
    meshcat.SetLine("planned_return", np.array([[0.0, 1.0], [0.0, 0.0], [0.3, 0.3]]))
    key = legend_html(meshcat, "replay 10x slower than real time")
    assert "planned return" in key and "ball (" in key and "slower than real time" in key
    assert "camera detections" not in key


def test_the_player_diagram_draws_itself_when_given_a_view(params, meshcat):
    """`drake-tt play --meshcat` runs the player with Drake's MeshcatVisualizer and the
    ball's pose publisher in its Diagram (drawn as it runs, recorded for --html)."""
    from drake_tt.control.player import build_player

    request = TOPSPIN.request()

    def kinds(loop):
        return {type(s) for s in loop.diagram.GetSystems()}

    plain = build_player(params, request.target, request.flight_time)
    viewed = build_player(params, request.target, request.flight_time, view=LiveView(meshcat))
    assert MeshcatVisualizer not in kinds(plain) and plain.visualizer is None
    assert {MeshcatVisualizer, BallPosePublisher} <= kinds(viewed)
    assert viewed.visualizer is not None
