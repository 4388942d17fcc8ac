"""Rallies between two robots from real serves (`python -m benchmarks.rallies`).

`drake-tt evaluate --rallies N` three times on the same seeded, model-legal real serves
(D'Ambrosio et al., ICRA 2025, CC-BY 4.0; `data/deepmind_serves.json`), the shipped
scenario (two kr6_rail robots), both aiming at the other half's middle, at most 50 shots:

1. `reality`: camera σ = 3 mm (20 ms latency, 2 % dropouts), every plan charged its
   measured compute time, every racket and table bounce drawn with the measured errors;
2. `model`: the same without the measured errors;
3. `perfect`: an exact camera (no noise, latency or dropouts) and free thinking
   (`--compute-ms 0`), the model's bounces.

100 rallies in the first mode (the target's), 30 in the others (``--rallies``).
Each run's folder (OUT/<mode>) keeps its rallies.jsonl, so an interrupted benchmark
resumes. Writes benchmarks/results/rallies.json (the three summaries, versions and
settings) and rallies.png (the length histograms). Takes about an hour on two cores.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from benchmarks.common import RESULTS, write_result

MODES = {
    "reality": ["--noise-mm", "3", "--reality"],
    "model": ["--noise-mm", "3"],
    "perfect": ["--noise-mm", "0", "--compute-ms", "0"],
}
TARGETS = {"median_length_reality": 50, "real_time_factor": 1.0}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument(
        "--rallies",
        default="reality=100,model=30,perfect=30",
        help="rallies per mode, MODE=N,... (default reality=100,model=30,perfect=30: the "
        "reality mode is the target's; the others are reported beside it)",
    )
    parser.add_argument("--max-shots", type=int, default=50)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--out", type=Path, default=Path("rally_runs"))
    args = parser.parse_args(argv)
    counts = {m: int(n) for m, n in (item.split("=") for item in args.rallies.split(","))}
    started = time.perf_counter()
    summaries = {}
    for mode, count in counts.items():
        out = args.out / mode
        command = [
            sys.executable, "-m", "drake_tt", "evaluate", "--rallies", str(count),
            "--max-shots", str(args.max_shots), "--workers", str(args.workers),
            "--out", str(out), "--no-progress", *MODES[mode],
        ]  # fmt: skip
        print(" ".join(command[2:]), flush=True)
        subprocess.run(command, check=True)
        summaries[mode] = json.loads((out / "rally_summary.json").read_text())
        s = summaries[mode]
        print(f"  {mode}: median {s['length']['median']}, mean {s['length']['mean']:.1f}, "
              f"p10 {s['length']['p10']}; ends {s['ends']}", flush=True)  # fmt: skip
    plot(summaries, RESULTS / "rallies.png")
    reality = summaries.get("reality")
    met = {}
    if reality is not None:
        met["median_length_reality"] = (
            reality["length"]["median"] >= TARGETS["median_length_reality"]
        )
        met["real_time_factor"] = (
            reality["real_time_factor"]["median"] <= TARGETS["real_time_factor"]
        )
    path = write_result("rallies", {
        "rallies": counts, "max_shots": args.max_shots, "workers": args.workers,
        "modes": {m: MODES[m] for m in summaries}, "summaries": summaries,
        "targets": TARGETS, "targets_met": met, "wall_time_s": time.perf_counter() - started,
    })  # fmt: skip
    print(f"wrote {path} and {RESULTS / 'rallies.png'}")
    return 0


def plot(summaries: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(summaries), figsize=(4.2 * len(summaries), 3.4),
                             sharey=True, constrained_layout=True)  # fmt: skip
    axes = np.atleast_1d(axes)
    for ax, (mode, s) in zip(axes, summaries.items(), strict=True):
        lengths = [int(k) for k, n in s["histogram"].items() for _ in range(n)]
        top = max(lengths + [1])
        ax.hist(lengths, bins=np.arange(-0.5, top + 1.5, 1), color="tab:blue")
        median = s["length"]["median"]
        ax.axvline(median, color="k", ls="--", lw=1)
        ax.set_title(f"{mode} ({s['played']} rallies): median {median:g}, mean "
                     f"{s['length']['mean']:.1f} shots", fontsize=9)  # fmt: skip
        ax.set_xlabel("rally length (shots landed)")
    axes[0].set_ylabel("rallies")
    fig.suptitle("rallies from real serves (D'Ambrosio et al., ICRA 2025, CC-BY 4.0)",
                 fontsize=9)  # fmt: skip
    fig.savefig(path, dpi=110)
    plt.close(fig)


if __name__ == "__main__":
    raise SystemExit(main())
