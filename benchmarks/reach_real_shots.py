"""Which real shots each cell can reach (`python -m benchmarks.reach_real_shots`).

The real-shot benchmark's seeded sample (200 rally shots of D'Ambrosio et al., ICRA 2025,
CC-BY 4.0; target and flight time as there), each planned and played in closed loop by
``drake-tt evaluate``'s per-shot function, for the rail cell behind the table and the one
standing closer (``kr6_rail_close``, which hits over the table). Reports, of the shots that
land on the robot's half, how many are out of the cell's reach and how many are returned
legally. Writes benchmarks/results/reach_real_shots.json.
"""

from __future__ import annotations

import argparse
import time

from benchmarks.common import write_result
from benchmarks.run import REAL_SHOT_FLIGHT_TIME, REAL_SHOT_TARGET, real_shots

CELLS = ("kr6_rail", "kr6_rail_close")
TARGET_OUT_OF_REACH = 0.01  # the best cell's share of landing shots out of its reach


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--shots", type=int, default=200)
    args = parser.parse_args(argv)
    started = time.perf_counter()
    cells = {}
    for cell in CELLS:
        s = real_shots(args.shots, cell)
        cells[cell] = s
        print(
            f"{cell}: of {s['landing_on_robot_half']} shots landing on the robot's half, "
            f"{s['out_of_reach_rate_landing']:.1%} out of reach, {s['legal_rate_landing']:.1%} "
            f"returned legally ({s['legal_rate_playable']:.1%} of the playable)",
            flush=True,
        )
    best = min(s["out_of_reach_rate_landing"] for s in cells.values())
    path = write_result("reach_real_shots", {
        "shots": args.shots,
        "target": REAL_SHOT_TARGET.tolist(),
        "flight_time_s": REAL_SHOT_FLIGHT_TIME,
        "cells": cells,
        "targets": {"out_of_reach_rate_landing_best": TARGET_OUT_OF_REACH},
        "targets_met": {"out_of_reach_rate_landing_best": best <= TARGET_OUT_OF_REACH},
        "wall_time_s": time.perf_counter() - started,
    })  # fmt: skip
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
