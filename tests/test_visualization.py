"""Meshcat replays: self-contained HTML that a real headless browser renders."""

import re
import shutil
from pathlib import Path

import numpy as np
import pytest

from drake_tt import Params, simulate_ball
from drake_tt.app.cli import main
from drake_tt.output.visualization import ReplayOptions, SceneReplay, render_html, start_meshcat

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")


@pytest.fixture(scope="module")
def meshcat():
    return start_meshcat()


@pytest.fixture(scope="module")
def replay_html(meshcat, tmp_path_factory):
    params = Params()
    # Dropped near our end, in front of the camera used below.
    run = simulate_ball(np.array([-1.0, 0.0, 0.25, 0, 0, 0, 0, -60.0, 0]), params, 0.2)
    replay = SceneReplay(meshcat, params)
    replay.set_camera([-1.75, -0.75, 0.45], [-1.0, 0.0, 0.15])
    replay.record(run)
    path = tmp_path_factory.mktemp("replay") / "replay.html"
    path.write_text(replay.html())
    return path


def test_recording_has_at_least_500_frames_per_simulated_second(meshcat):
    params = Params()
    run = simulate_ball(np.array([-1.0, 0.0, 0.3, 0, 0, 0, 0, 0, 0]), params, 0.1)
    options = ReplayOptions()
    replay = SceneReplay(meshcat, params, options)
    replay.record(run)
    animation = meshcat.get_mutable_recording()
    # Frames are replay seconds x animation rate; replay time = simulated time x slowdown.
    frames_per_simulated_second = animation.frames_per_second() * options.slowdown
    assert frames_per_simulated_second >= 500
    assert options.slowdown > 1  # slow motion by default


def test_html_replay_is_self_contained(replay_html):
    text = replay_html.read_text()
    assert len(text) > 100_000
    # No tag loads anything from elsewhere (scripts, styles, images, frames).
    tag = r"""<(?:script|link|img|iframe)\b[^>]*\b(?:src|href)\s*=\s*["']?(?:https?:)?//"""
    external = re.findall(tag, text, flags=re.IGNORECASE)
    assert external == []
    assert "<script" in text and "animation" in text


@pytest.mark.skipif(CHROMIUM is None, reason="no chromium here (.ci/run installs Debian's)")
def test_browser_renders_table_and_ball(replay_html, tmp_path):
    from PIL import Image

    screenshot = tmp_path / "shot.png"
    render_html(str(replay_html), str(screenshot))
    pixels = np.asarray(Image.open(screenshot).convert("RGB")).astype(int)
    r, g, b = pixels[..., 0], pixels[..., 1], pixels[..., 2]
    blue = (b > 90) & (b > r + 50) & (b > g + 30)  # the table top (0.05, 0.2, 0.55)
    orange = (r > 180) & (g > 60) & (g < 170) & (b < 70)  # the ball (1.0, 0.45, 0.0)
    assert blue.mean() > 0.05, f"table blue covers {blue.mean():.1%} of the screenshot"
    assert orange.sum() > 30, f"only {orange.sum()} ball-orange pixels"


def test_simulate_writes_html(tmp_path, capsys):
    path = tmp_path / "sim.html"
    code = main(
        [
            "simulate",
            "--position",
            "-0.9,0,0.25",
            "--velocity",
            "-5,0,0.6",
            "--racket-position",
            "-1.6,0,0.25",
            "--racket-normal",
            "1,0,0",
            "--duration",
            "0.4",
            "--html",
            str(path),
        ]
    )
    assert code == 0 and path.stat().st_size > 100_000
    assert "wrote replay" in capsys.readouterr().out


def test_html_into_missing_folder_is_a_clear_error(tmp_path, capsys):
    code = main(
        [
            "simulate",
            "--position",
            "1,0,0.3",
            "--velocity",
            "-4,0,1",
            "--html",
            str(Path(tmp_path) / "nope" / "x.html"),
        ]
    )
    assert code == 2 and "--html" in capsys.readouterr().err
