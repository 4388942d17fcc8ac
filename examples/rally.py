"""Two robots play a rally from a launcher ball: the rally's JSON, its figure (the ball's
path over the table, shot by shot), a Meshcat replay and, with Debian's headless Chromium,
a still of it (the README's picture)."""

from __future__ import annotations

import sys

import numpy as np

from drake_tt.app.rally_cmd import LAUNCHER_BALL
from drake_tt.control.match import rally
from drake_tt.control.player import PlayerConfig
from drake_tt.core.params import Params
from drake_tt.evaluation.reporting import example_parser, write_json
from drake_tt.output.plots import plot_rally
from drake_tt.output.serialize import dumps, match_json
from drake_tt.output.visualization import LiveReplay, render_html, start_meshcat


def main(argv: list[str] | None = None) -> int:
    parser = example_parser(__doc__, "out")
    parser.add_argument("--no-png", action="store_true", help="write no still of the replay")
    parser.add_argument("--shots", type=int, default=6, help="the rally's most shots (default 6)")
    args = parser.parse_args(argv)
    shots = 1 if args.quick else args.shots
    args.out.mkdir(parents=True, exist_ok=True)
    params = Params()
    replay = LiveReplay(start_meshcat(), params, live=False)
    replay.set_camera([0.0, -3.4, 1.6], [0.0, 0.0, 0.1])
    # A fixed 20 ms budget per plan (every plan still takes effect only after it), so that
    # the example plays the same rally on any machine.
    result = rally(
        np.array(LAUNCHER_BALL), serve=False, params=params,
        config=PlayerConfig(compute_s=0.02), max_shots=shots, view=replay.view,
    )  # fmt: skip
    replay.finish(result.ball)
    print(f"{result.length} shots landed; {result.call.reason}")
    (args.out / "rally.json").write_text(dumps(match_json(result)) + "\n")
    plot_rally(result, params, str(args.out / "rally.png"))
    html = args.out / "rally.html"
    html.write_text(replay.html())
    write_json(args.out / "rally_example.json", {
        "shots_landed": result.length, "end": result.call.end.value,
        "fault": None if result.call.fault is None else result.call.fault.value,
        "hitters": [s.robot for s in result.shots],
        "simulated_s": result.simulated_s, "real_time_factor": result.real_time_factor,
    })  # fmt: skip
    print(f"wrote {args.out / 'rally.png'} and {html}")
    if not (args.quick or args.no_png):
        still = args.out / "rally_replay.png"
        render_html(str(html), str(still), size=(1100, 650), virtual_time_ms=4000)
        print(f"wrote {still}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
