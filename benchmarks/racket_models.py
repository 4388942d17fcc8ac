"""The racket maps against measured bounces (the targets' table in docs/models.md): the
shipped tt_rackets slice (data/tt_rackets; Gossard 2026, MIT) scored with the report's
constant map, the best constant map per racket, and the fitted presets — in-sample and
5-fold cross-validated.

    python -m benchmarks.racket_models [--write-presets]

Writes benchmarks/results/racket_models.json; ``--write-presets`` also rewrites the preset
files (drake_tt/core/presets/<rubber>.toml) from the fits. The ``inverted`` preset is the
default racket (drake_tt.core.params.RacketParams), so its values are checked, not written.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import statistics
from pathlib import Path

from benchmarks.common import stamp
from drake_tt.calibration.racket_fit import (
    PRESET_RACKETS,
    Bounces,
    RacketModel,
    cross_validated_errors,
    fit_racket,
    racket_errors,
    racket_toml,
    shipped_bounces,
)
from drake_tt.core.params import PRESET_FOLDER, Params, load_params

RESULTS = Path(__file__).resolve().parent / "results"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--write-presets", action="store_true")
    parser.add_argument("--out", type=Path, default=RESULTS / "racket_models.json")
    args = parser.parse_args(argv)
    base = Params()
    report = load_params("seed_report")
    rows, presets = [], {}
    for name, rackets in PRESET_RACKETS.items():
        data = {i: shipped_bounces(i) for i in rackets}
        fitted = fit_racket(Bounces.concatenate(list(data.values())), base)
        presets[name] = dataclasses.asdict(fitted)
        if args.write_presets and name != "inverted":
            header = (
                f"Racket preset {name!r}: fitted by drake-tt fit racket on the shipped tt_rackets\n"
                f"bounces of racket(s) {', '.join(f'{i:02d}' for i in rackets)} (data/tt_rackets;\n"
                "Gossard 2026, arXiv 2604.11349, MIT).\n"
                "Scores: benchmarks/results/racket_models.json."
            )
            (PRESET_FOLDER / f"{name}.toml").write_text(racket_toml(fitted, header))
        shipped = load_params(name)  # what users get from --params NAME
        cv = cross_validated_errors(list(data.values()), base)
        for (i, b), cv_i in zip(data.items(), cv, strict=True):
            own_constant = fit_racket(b, base, RacketModel.CONSTANT)
            own_cv = cross_validated_errors([b], base)[0]
            rows.append(
                {
                    "racket": i,
                    "preset": name,
                    "bounces": len(b),
                    "report_constant_map": racket_errors(b, report).to_dict(),
                    "best_constant_map": racket_errors(
                        b, dataclasses.replace(base, racket=own_constant)
                    ).to_dict(),
                    "preset_in_sample": racket_errors(b, shipped).to_dict(),
                    "preset_cross_validated": cv_i.to_dict(),
                    "own_fit_cross_validated": own_cv.to_dict(),
                }
            )
    default_group = [r for r in rows if r["preset"] in ("inverted", "short_pips")]
    other = [r for r in rows if r["preset"] not in ("inverted", "short_pips")]

    def mean(key, field, group):
        return statistics.fmean(r[key][field] for r in group)

    # The default preset on the short-pips racket too (the first two rows of the targets' table).
    default = Params()
    for r in default_group:
        r["default_preset"] = racket_errors(shipped_bounces(r["racket"]), default).to_dict()
    summary = {
        "inverted_and_short_pips_default_preset": {
            "velocity_mean": mean("default_preset", "velocity", default_group),
            "velocity_max": max(r["default_preset"]["velocity"] for r in default_group),
            "spin_y_mean": mean("default_preset", "spin_y", default_group),
            "report_constant_velocity_mean": mean("report_constant_map", "velocity", default_group),
            "report_constant_spin_y_mean": mean("report_constant_map", "spin_y", default_group),
            "targets": {"velocity": 0.28, "spin_y": 15.0},
        },
        "pips_and_anti_spin_presets": {
            str(r["racket"]): {
                "preset": r["preset"],
                "velocity_in_sample": r["preset_in_sample"]["velocity"],
                "velocity_cross_validated": r["preset_cross_validated"]["velocity"],
                "report_constant_velocity": r["report_constant_map"]["velocity"],
            }
            for r in other
        },
        "spin_z_max_over_presets": max(r["preset_in_sample"]["spin_z"] for r in rows),
        "spin_z_report_constant_range": [
            min(r["report_constant_map"]["spin_z"] for r in rows),
            max(r["report_constant_map"]["spin_z"] for r in rows),
        ],
    }
    out = {
        **stamp(),
        "data": "data/tt_rackets (814 bounces; Gossard 2026, arXiv 2604.11349, MIT)",
        "command": "python -m benchmarks.racket_models",
        "presets_fitted": presets,
        "rackets": rows,
        "summary": summary,
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(out, indent=2) + "\n")
    print(
        f"{'racket':>6} {'preset':<12} {'report map':>10} {'best const':>10} "
        f"{'preset':>8} {'preset CV':>9} {'own CV':>8} | {'ω_y':>6} {'ω_z':>6} (preset)"
    )
    for r in rows:
        print(
            f"{r['racket']:>6} {r['preset']:<12} {r['report_constant_map']['velocity']:>10.3f} "
            f"{r['best_constant_map']['velocity']:>10.3f} "
            f"{r['preset_in_sample']['velocity']:>8.3f} "
            f"{r['preset_cross_validated']['velocity']:>9.3f} "
            f"{r['own_fit_cross_validated']['velocity']:>8.3f} | "
            f"{r['preset_in_sample']['spin_y']:>6.1f} {r['preset_in_sample']['spin_z']:>6.1f}"
        )
    s = summary["inverted_and_short_pips_default_preset"]
    print(
        f"default preset on inverted + short pips: velocity RMSE mean {s['velocity_mean']:.3f} "
        f"m/s (max {s['velocity_max']:.3f}; target 0.28), ω_y mean {s['spin_y_mean']:.1f} rad/s "
        f"(target 15); report map {s['report_constant_velocity_mean']:.3f} m/s, "
        f"{s['report_constant_spin_y_mean']:.1f} rad/s"
    )
    print(
        f"ω_z RMSE, worst preset racket: {summary['spin_z_max_over_presets']:.1f} rad/s (target 12)"
    )
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
