"""Meshcat: the scene, the spinning ball and its trace, recorded as a slow-motion replay.

A replay is recorded from logged trajectories, not while simulating: every frame sets the
arm's joint angles in a visual copy of the scene (:func:`drake_tt.robot.scene.add_scene`) and
the ball's pose, at ``fps`` frames per *simulated* second (≥ 500 by default, far above the
ball's spin frequency so that the spin does not alias, report §IV-D), and it plays back
``slowdown`` times slower than real time. :meth:`SceneReplay.html` returns Meshcat's
self-contained HTML (``StaticHtml``), which opens without a network.

A closed loop is drawn *while it runs* instead (:class:`LiveReplay`): the diagram's own
``MeshcatVisualizer`` and ball publisher (:class:`drake_tt.control.closed_loop.LiveView`)
draw each frame and record it in the Meshcat's recording at simulated time; the HTML of
that recording plays ``slowdown`` times slower (the animation's time scale).

Every replay draws the planned return as the arc the plan predicts (:func:`planned_return_path`)
and carries a legend of what it shows (an HTML key over the 3-D view).
"""

from __future__ import annotations

import html as html_text
import logging
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from pydrake.geometry import (
    Cylinder,
    Meshcat,
    MeshcatVisualizer,
    MeshcatVisualizerParams,
    Rgba,
    Role,
    Sphere,
)
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.systems.framework import DiagramBuilder

from drake_tt.core import physics
from drake_tt.core.params import Params
from drake_tt.robot.cell import RobotCell
from drake_tt.robot.scene import add_scene
from drake_tt.sim.simulator import BallRun, RacketState

if TYPE_CHECKING:  # the planner and the closed loop load only when a replay needs them
    from drake_tt.planning.ball_types import BallPlan, RacketHit

BALL_ORANGE = Rgba(1.0, 0.45, 0.0, 1.0)
STRIPE = Rgba(0.1, 0.1, 0.1, 1.0)
TRACE = Rgba(1.0, 0.75, 0.2, 1.0)
PLANNED = Rgba(0.85, 0.1, 0.75, 1.0)
RACKET_RED = Rgba(0.8, 0.05, 0.05, 1.0)
DETECTIONS = Rgba(0.1, 0.9, 0.3, 1.0)
ESTIMATE = Rgba(0.2, 0.5, 1.0, 1.0)
PLANNED_RETURN_PATH = "planned_return"
# RK4 sub-steps per step of the plan's knots when drawing its return: 16 puts a point
# every ~5 mm of a 6 m/s return with the default 4 + 4 steps.
RETURN_SUBSTEPS = 16

# What the legend can name: (Meshcat path, label, colour); it lists the paths drawn.
LEGEND = (
    ("ball", "ball (the dark band and dot show its spin)", BALL_ORANGE),
    ("trace", "the simulated ball's path", TRACE),
    (PLANNED_RETURN_PATH, "the planned return (the plan's flight from the hit)", PLANNED),
    ("free_racket", "racket (moving as planned, no arm)", RACKET_RED),
    ("player/detections", "camera detections", DETECTIONS),
    ("player/estimate", "the estimator's track", ESTIMATE),
)


@dataclass(frozen=True)
class ReplayOptions:
    fps: float = 500.0  # frames per simulated second
    slowdown: float = 10.0  # playback is this many times slower than real time

    def __post_init__(self) -> None:
        if not (self.fps >= 1.0 and self.slowdown > 0.0):
            raise ValueError(f"replay needs fps >= 1 and slowdown > 0, got {self}")


def start_meshcat() -> Meshcat:
    """A Meshcat server on the first free local port from 7000 (its URL: ``web_url()``)."""
    logging.getLogger("drake").setLevel(logging.WARNING)
    return Meshcat()


def _hex(rgba: Rgba) -> str:
    return "#" + "".join(f"{round(255 * c):02x}" for c in (rgba.r(), rgba.g(), rgba.b()))


def legend_html(meshcat: Meshcat, note: str | None = None) -> str:
    """An HTML key (fixed in the page's corner) naming the colour of every :data:`LEGEND`
    path drawn on ``meshcat``, with an optional closing ``note``."""
    rows = [
        f'<div><span style="display:inline-block;width:18px;height:5px;margin:0 6px 2px 0;'
        f'background:{_hex(rgba)}"></span>{html_text.escape(label)}</div>'
        for path, label, rgba in LEGEND
        if meshcat.HasPath(path)
    ]
    if note:
        rows.append(f'<div style="margin-top:3px;color:#333">{html_text.escape(note)}</div>')
    return (
        '<div id="drake-tt-legend" style="position:fixed;left:10px;bottom:10px;z-index:10;'
        "background:rgba(255,255,255,0.88);color:#000;font:13px sans-serif;padding:6px 9px;"
        'border-radius:4px;pointer-events:none">' + "".join(rows) + "</div>"
    )


def replay_html(meshcat: Meshcat, time_scale: float = 1.0, note: str | None = None) -> str:
    """Meshcat's self-contained ``StaticHtml`` with the legend and, unless ``time_scale``
    is 1, its recording played at that speed (0.1: ten times slower)."""
    page = meshcat.StaticHtml()
    extra = legend_html(meshcat, note)
    if time_scale != 1.0:
        # The animation's mixer is made when the recording loads (after the page's
        # scripts ran): set its time scale once the recording's actions exist.
        extra += (
            "<script>(function () { var tries = 0; var timer = setInterval(function () {"
            " var animator = viewer.animator;"
            " if (animator.actions.length > 0 || ++tries > 1200) {"
            f" animator.mixer.timeScale = {float(time_scale)!r}; clearInterval(timer); }}"
            " }, 25); })();</script>"
        )
    at = page.rfind("</body>")
    return page[:at] + extra + page[at:] if at >= 0 else page + extra


def _flight_path(times: np.ndarray, states: np.ndarray, params: Params, substeps: int):
    """Positions (M, 3) along consecutive RK4 knots, each step re-integrated in
    ``substeps`` steps of the shared flight dynamics; every knot is on the path."""
    points = [states[0, 0:3]]
    for k in range(len(times) - 1):
        h = (times[k + 1] - times[k]) / substeps
        x = states[k]
        for _ in range(substeps - 1):
            x = physics.rk4_step(x, h, params)
            points.append(x[0:3])
        points.append(states[k + 1, 0:3])
    return np.array(points)


def planned_return_path(
    plan: BallPlan, params: Params, substeps: int = RETURN_SUBSTEPS
) -> np.ndarray | None:
    """The plan's return flight, hit → net plane → landing, as points (3, M): its knots
    with each RK4 step between them re-integrated in ``substeps`` steps of the shared
    flight dynamics (the plan's own model), so the arc passes through every knot.
    None for a plan without a hit."""
    if plan.hit is None or plan.knots is None:
        return None
    pieces = []
    for phase in ("return", "descent"):
        times, states = plan.knots.of(phase)
        if len(times) > 1:
            pieces.append(_flight_path(times, states, params, substeps))
    if not pieces:
        return None
    return np.vstack(pieces).T


def return_path_from_hit(
    hit: RacketHit, params: Params, step: float = 0.002, max_time: float = 3.0
) -> np.ndarray:
    """The return flight from a hit's ball state after the impact down to the landing
    height (the ball's centre one radius above the table top), integrated with the shared
    flight dynamics every ``step`` s: points (3, M), the last one on the landing height."""
    radius = params.ball.radius
    x = np.concatenate([hit.ball_position, hit.ball_velocity_after, hit.ball_spin_after])
    points = [x[0:3]]
    for _ in range(int(max_time / step)):
        nxt = physics.rk4_step(x, step, params)
        if nxt[2] <= radius and nxt[5] < 0.0:
            s = (x[2] - radius) / (x[2] - nxt[2])
            points.append(x[0:3] + s * (nxt[0:3] - x[0:3]))
            break
        x = nxt
        points.append(x[0:3])
    return np.array(points).T


def draw_planned_return(meshcat: Meshcat, path: np.ndarray | None) -> None:
    """Draws a planned return's points (3, M) as a line in :data:`PLANNED`."""
    if path is not None and path.shape[1] > 1:
        meshcat.SetLine(PLANNED_RETURN_PATH, path, 3.0, PLANNED)


def _prepare_scene(meshcat: Meshcat, params: Params) -> None:
    """The ball's shapes, no grid and axes, the default camera."""
    _ball_frames(meshcat, params.ball.radius)
    meshcat.SetProperty("/Grid", "visible", False)
    meshcat.SetProperty("/Axes", "visible", False)
    _point_camera(meshcat, np.array([-3.3, -1.9, 0.9]), np.array([-0.9, 0.0, 0.1]))


def _point_camera(meshcat: Meshcat, camera_in_world, target_in_world) -> None:
    meshcat.SetCameraPose(
        camera_in_world=np.asarray(camera_in_world, dtype=float),
        target_in_world=np.asarray(target_in_world, dtype=float),
    )


def _ball_frames(meshcat: Meshcat, radius: float) -> None:
    meshcat.SetObject("ball/sphere", Sphere(radius), BALL_ORANGE)
    # A dark band round the equator and a dot on it: any spin axis shows.
    meshcat.SetObject("ball/band", Cylinder(1.03 * radius, 0.3 * radius), STRIPE)
    meshcat.SetObject("ball/dot", Sphere(0.3 * radius), STRIPE)
    meshcat.SetTransform("ball/dot", RigidTransform(np.array([1.0 * radius, 0.0, 0.0])))


def _free_racket_frames(meshcat: Meshcat, radius: float) -> None:
    meshcat.SetObject("free_racket/face", Cylinder(radius, 0.002), RACKET_RED)
    meshcat.SetTransform("free_racket/face", RigidTransform(np.array([0, 0, -0.001])))
    meshcat.SetObject("free_racket/back", Cylinder(radius, 0.004), Rgba(0.8, 0.62, 0.4, 1))
    meshcat.SetTransform("free_racket/back", RigidTransform(np.array([0, 0, -0.004])))


class SceneReplay:
    """The scene on a Meshcat, and a recorder of replays over it."""

    def __init__(
        self,
        meshcat: Meshcat,
        params: Params,
        options: ReplayOptions | None = None,
        cell: RobotCell | None = None,
    ):
        self.meshcat = meshcat
        self.params = params
        self.options = options or ReplayOptions()
        builder = DiagramBuilder()
        self.scene = add_scene(builder, cell=cell)
        self.home = self.scene.cell.home
        self.visualizer = MeshcatVisualizer.AddToBuilder(
            builder,
            self.scene.scene_graph,
            meshcat,
            MeshcatVisualizerParams(
                publish_period=self.options.slowdown / self.options.fps,
                role=Role.kIllustration,
                prefix="scene",
            ),
        )
        self.diagram = builder.Build()
        self.context = self.diagram.CreateDefaultContext()
        self.plant_context = self.scene.plant.GetMyMutableContextFromRoot(self.context)
        _prepare_scene(meshcat, params)

    def set_camera(self, camera_in_world: np.ndarray, target_in_world: np.ndarray) -> None:
        """Points the default camera (W coordinates, m)."""
        _point_camera(self.meshcat, camera_in_world, target_in_world)

    def draw_plan(self, plan: BallPlan) -> None:
        """Draws ``plan``'s return (:func:`planned_return_path`)."""
        draw_planned_return(self.meshcat, planned_return_path(plan, self.params))

    def record(
        self,
        ball: BallRun,
        arm_positions: Callable[[float], np.ndarray] | None = None,
        free_racket: RacketState | None = None,
    ) -> None:
        """Records ``ball`` (with the arm at ``arm_positions(t)``, or at home) as the
        replay; with ``free_racket`` the arm is hidden and that racket flies instead."""
        meshcat, options = self.meshcat, self.options
        plant = self.scene.plant
        meshcat.SetLine("trace", ball.position.T, 2.0, TRACE)
        if free_racket is not None:
            _free_racket_frames(meshcat, self.params.racket.radius)
            meshcat.SetProperty("scene/kr6_arm", "visible", False)
            meshcat.SetProperty("scene/linear_axis", "visible", False)
            meshcat.SetProperty("scene/racket", "visible", False)
        rotations = ball.orientation()
        duration = float(ball.time[-1])
        frames = int(np.floor(duration * options.fps + 1e-9)) + 1
        self.visualizer.DeleteRecording()
        self.visualizer.StartRecording(set_transforms_while_recording=False)
        for k in range(frames):
            t = k / options.fps
            replay_time = t * options.slowdown
            q = self.home if arm_positions is None else arm_positions(t)
            plant.SetPositions(self.plant_context, np.asarray(q, dtype=float))
            self.context.SetTime(replay_time)
            self.diagram.ForcedPublish(self.context)
            i = min(int(np.searchsorted(ball.time, t - 1e-9)), len(ball.time) - 1)
            position = np.array([np.interp(t, ball.time, ball.position[:, j]) for j in range(3)])
            X_WB = RigidTransform(RotationMatrix(rotations[i]), position)
            meshcat.SetTransform("ball", X_WB, replay_time)
            if free_racket is not None:
                X_WR = RigidTransform(
                    RotationMatrix(free_racket.rotation),
                    free_racket.position + t * free_racket.velocity,
                )
                meshcat.SetTransform("free_racket", X_WR, replay_time)
        self.visualizer.StopRecording()
        self.visualizer.PublishRecording()

    def html(self) -> str:
        """The self-contained HTML replay (Meshcat's ``StaticHtml``) with its legend."""
        return replay_html(self.meshcat, note=_slow_note(self.options))


def _slow_note(options: ReplayOptions) -> str:
    return f"replay {options.slowdown:g}x slower than real time"


class LiveReplay:
    """A closed loop drawn on ``meshcat`` as it runs: pass :attr:`view` to
    :func:`drake_tt.control.closed_loop.run_closed_loop` (its ``MeshcatVisualizer`` and
    ball publisher draw a frame every 1 / ``options.fps`` simulated seconds and record it),
    then :meth:`finish` with the run's ball; :meth:`html` is the recording, played
    ``options.slowdown`` times slower. With ``live=False`` frames are only recorded."""

    def __init__(
        self,
        meshcat: Meshcat,
        params: Params,
        options: ReplayOptions | None = None,
        live: bool = True,
    ):
        self.meshcat = meshcat
        self.params = params
        from drake_tt.control.closed_loop import LiveView

        self.options = options or ReplayOptions()
        self.view = LiveView(meshcat, publish_period=1.0 / self.options.fps, live=live)
        _prepare_scene(meshcat, params)

    def draw_plan(self, plan: BallPlan) -> None:
        """Draws ``plan``'s return (:func:`planned_return_path`)."""
        draw_planned_return(self.meshcat, planned_return_path(plan, self.params))

    def set_camera(self, camera_in_world: np.ndarray, target_in_world: np.ndarray) -> None:
        """Points the default camera (W coordinates, m)."""
        _point_camera(self.meshcat, camera_in_world, target_in_world)

    def finish(self, ball: BallRun) -> None:
        """Draws the run's ball path (the trace)."""
        self.meshcat.SetLine("trace", ball.position.T, 2.0, TRACE)

    def html(self) -> str:
        """The self-contained HTML of the run's recording, with its legend."""
        options = self.options
        return replay_html(self.meshcat, 1.0 / options.slowdown, _slow_note(options))


def render_html(
    html_path: str, png_path: str, size: tuple[int, int] = (1000, 700), virtual_time_ms: int = 1500
) -> None:
    """Renders an HTML replay to a PNG with Debian's headless Chromium (software WebGL,
    no network); raises ``FileNotFoundError`` when no Chromium is installed."""
    import shutil
    import subprocess
    import tempfile
    from pathlib import Path

    chromium = shutil.which("chromium") or shutil.which("chromium-browser")
    if chromium is None:
        raise FileNotFoundError("no chromium on PATH (apt-get install chromium)")
    subprocess.run(
        [
            chromium, "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic",
            "--no-first-run", "--disable-background-networking", "--disable-component-update",
            "--disable-sync", f"--user-data-dir={tempfile.mkdtemp()}",
            "--enable-unsafe-swiftshader", "--use-angle=swiftshader",
            f"--window-size={size[0]},{size[1]}", f"--virtual-time-budget={virtual_time_ms}",
            f"--screenshot={Path(png_path).resolve()}", Path(html_path).resolve().as_uri(),
        ],
        check=True, capture_output=True, timeout=120,
    )  # fmt: skip


def write_ball_replay(
    path: str | None,
    params: Params,
    ball: BallRun,
    free_racket: RacketState | None = None,
    meshcat: Meshcat | None = None,
    options: ReplayOptions | None = None,
    cell: RobotCell | None = None,
) -> Meshcat:
    """Records ``ball`` on ``meshcat`` (a new one if None) and writes the HTML to ``path``."""
    meshcat = meshcat or start_meshcat()
    replay = SceneReplay(meshcat, params, options, cell=cell)
    replay.record(ball, free_racket=free_racket)
    if path:
        with open(path, "w") as f:
            f.write(replay.html())
    return meshcat


def draw_player_overlay(meshcat: Meshcat, result, params: Params | None = None) -> None:
    """The player loop's view on top of a replay (a :class:`PlayResult`): the camera's
    detections (points), the estimator's track (line) and the return the stroke played
    was planned for (its arc, from the planned hit with ``params``' flight model, the
    defaults when None); the true ball is the replay's ball and trace."""
    from pydrake.perception import PointCloud

    if result.detections:
        seen = np.array([d[1] for d in result.detections]).T
        cloud = PointCloud(seen.shape[1])
        cloud.mutable_xyzs()[:] = seen
        meshcat.SetObject("player/detections", cloud, 0.012, DETECTIONS)
    end = result.hit.time if result.hit is not None else np.inf
    track = np.array([h[1][0:3] for h in result.history if h[0] <= end])
    if len(track) > 1:
        meshcat.SetLine("player/estimate", track.T, 3.0, ESTIMATE)
    if result.planned_hit is not None:
        path = return_path_from_hit(result.planned_hit, params or Params())
        draw_planned_return(meshcat, path)
