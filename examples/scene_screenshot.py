"""Renders the scene — arm at home, table, net and a topspin ball with its trace — to an
HTML replay and, with Debian's headless Chromium, to a PNG (the README's picture)."""

from __future__ import annotations

import sys

import numpy as np

from drake_tt import Params, simulate_ball
from drake_tt.evaluation.reporting import example_parser
from drake_tt.output.visualization import SceneReplay, render_html, start_meshcat


def main(argv: list[str] | None = None) -> int:
    parser = example_parser(__doc__, "out")
    parser.add_argument("--no-png", action="store_true", help="write only the HTML")
    args = parser.parse_args(argv)
    # --quick: a shorter flight and no browser rendering.
    duration = 0.3 if args.quick else 0.75
    if args.quick:
        args.no_png = True
    args.out.mkdir(parents=True, exist_ok=True)
    params = Params()
    # A topspin ball from the opponent's end line towards the robot.
    ball = np.array([1.3, 0.25, 0.3, -5.0, -0.1, 1.4, 0.0, -80.0, 0.0])
    run = simulate_ball(ball, params, duration)
    replay = SceneReplay(start_meshcat(), params)
    replay.set_camera([-3.0, -1.7, 0.8], [-0.8, 0.0, 0.0])
    replay.record(run)
    html = args.out / "scene.html"
    html.write_text(replay.html())
    print(f"wrote {html}")
    if not args.no_png:
        png = args.out / "scene.png"
        render_html(str(html), str(png), size=(1000, 650), virtual_time_ms=2500)
        print(f"wrote {png}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
