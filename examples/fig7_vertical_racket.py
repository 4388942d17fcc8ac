"""Report Fig. 7: topspin and backspin balls off a vertical racket.

The same ball (towards the robot, −x) meets a resting racket whose face is vertical
(normal +x): with topspin (ω_y < 0) it leaves upwards and flies long, with backspin
(ω_y > 0) it leaves downwards and drops short. Writes a side-view plot, two replays and
the numbers as JSON.
"""

from __future__ import annotations

import sys

import numpy as np

from drake_tt import Params, RacketState, simulate_ball
from drake_tt.core.physics import frame_from_normal
from drake_tt.evaluation.reporting import example_parser, step, write_json
from drake_tt.output.plots import Trace, plot_traces
from drake_tt.output.visualization import write_ball_replay

RACKET = RacketState(position=np.array([-1.6, 0.0, 0.25]), rotation=frame_from_normal([1, 0, 0]))
START = np.array([-0.9, 0.0, 0.25, -5.0, 0.0, 0.6])


def main(argv: list[str] | None = None) -> int:
    args = example_parser(__doc__, "out/fig7").parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    params = Params()
    results, traces = {}, []
    for name, spin, color in (("topspin", -150.0, "tab:red"), ("backspin", 150.0, "tab:blue")):
        with step(f"simulating {name} off the vertical racket"):
            run = simulate_ball(
                np.concatenate([START, [0.0, spin, 0.0]]), params, 0.8, racket=RACKET
            )
        hit = run.events_of("racket")[0]
        results[name] = {
            "vz_after_m_s": float(hit.velocity_after[2]),
            "vx_after_m_s": float(hit.velocity_after[0]),
        }
        traces.append(
            Trace(
                f"{name}, ω_y = {spin:+.0f} rad/s",
                run.position,
                color,
                RACKET.position,
                RACKET.normal,
                params.racket.radius,
            )
        )
        if not args.quick:
            with step(f"recording the {name} replay"):
                write_ball_replay(
                    str(args.out / f"fig7_{name}.html"), params, run, free_racket=RACKET
                )
        print(f"{name}: leaves the racket with v_z = {hit.velocity_after[2]:+.2f} m/s")
    plot_traces(
        traces,
        str(args.out / "fig7_vertical_racket.png"),
        "Fig. 7: off a vertical racket topspin goes up, backspin down",
        annotate_elevation=False,
    )
    print(f"wrote {args.out / 'fig7_vertical_racket.png'}")
    holds = results["topspin"]["vz_after_m_s"] > 0 > results["backspin"]["vz_after_m_s"]
    write_json(args.out / "fig7_vertical_racket.json", {**results, "holds": bool(holds)})
    return 0 if holds else 1


if __name__ == "__main__":
    sys.exit(main())
