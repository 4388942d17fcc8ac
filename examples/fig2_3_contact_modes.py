"""Report Figs. 2–3: the contact-mode sequence of one planned return.

Flight → table (our half) → flight → racket → flight → net plane → flight → table
(opponent's half): the planned knots of each phase, the racket drawn at the hit at the
planned pose, and the re-simulated ball on top. Writes the plot, a replay of the
closed-loop rally and the knots as JSON.
"""

from __future__ import annotations

import sys

import numpy as np

from drake_tt import Params
from drake_tt.control.rally import plan_rally
from drake_tt.evaluation.reporting import example_parser, step, write_json
from drake_tt.evaluation.scenarios import STANDARD
from drake_tt.output.plots import Trace, plot_traces
from drake_tt.output.visualization import SceneReplay, start_meshcat

COLORS = {
    "incoming": "tab:purple",
    "approach": "tab:green",
    "return": "tab:orange",
    "descent": "tab:red",
}


def main(argv: list[str] | None = None) -> int:
    args = example_parser(__doc__, "out/fig2_3").parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    params = Params()
    scenario = next(s for s in STANDARD if s.name == "sidespin_left")
    with step(f"planning and simulating '{scenario.name}'"):
        rally = plan_rally(scenario.request(), params)
    plan, loop = rally.ball, rally.closed_loop
    hit = plan.hit
    traces = [
        Trace(
            "closed-loop simulation",
            loop.ball.position,
            "0.6",
            hit.racket_position,
            hit.racket_normal,
            params.racket.radius,
            width=1.0,
        )
    ]
    for phase, color in COLORS.items():
        _, states = plan.knots.of(phase)
        traces.append(
            Trace(f"{phase}: {len(states)} planned knots", states[:, 0:3], color, style="o")
        )
    plot_traces(
        traces,
        str(args.out / "fig2_3_contact_modes.png"),
        "Figs. 2–3: contact modes of a planned return",
        target=scenario.target,
    )
    print(f"wrote {args.out / 'fig2_3_contact_modes.png'}")
    if not args.quick:
        with step("recording the replay"):
            replay = SceneReplay(start_meshcat(), params)
            replay.record(loop.ball, arm_positions=loop.arm_positions)
            (args.out / "fig2_3_contact_modes.html").write_text(replay.html())
    events = [e.kind for e in loop.ball.events]
    print(
        f"mode sequence in simulation: {' -> '.join(events)}; planned hit at "
        f"t = {hit.time:.3f} s, landing {np.round(plan.landing_position[0:2], 3).tolist()} m"
    )
    write_json(
        args.out / "fig2_3_contact_modes.json",
        {
            "events": events,
            "phases": sorted(set(plan.knots.phase), key=list(COLORS).index),
            "hit_time_s": hit.time,
            "racket_position_m": hit.racket_position.tolist(),
            "racket_normal": hit.racket_normal.tolist(),
            "planned_landing_m": plan.landing_position.tolist(),
            "closed_loop_landing_error_m": loop.landing_error_m,
        },
    )
    return 0 if events == ["table", "racket", "table"] and rally.ok else 1


if __name__ == "__main__":
    sys.exit(main())
