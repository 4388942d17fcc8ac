"""``drake-tt fit``: racket maps and flight coefficients fitted to measurements."""

from __future__ import annotations

import argparse

from drake_tt.app import common
from drake_tt.app.common import UsageError


def add_parser(sub) -> None:
    parser = sub.add_parser(
        "fit",
        help="fit the physics to measurements: a racket map, or flight and table coefficients",
        description="Fit drake_tt's physical parameters to measured balls (docs/models.md).",
    )
    fit_sub = parser.add_subparsers(dest="what", parser_class=common.Parser, required=True)
    racket = fit_sub.add_parser(
        "racket",
        help="a racket map from measured bounces (tt_rackets CSV layout)",
        description=(
            "Least-squares racket map (k_p and its slip slope, e_r and its speed slope, the "
            "normal spin damping) from bounces off a racket at rest, columns "
            "wbx,wby,wbz,wax,way,waz,vix,viz,vox,voz (data/tt_rackets/README.md)."
        ),
    )
    racket.add_argument("--data", required=True, nargs="+", metavar="CSV", help="bounce file(s)")
    racket.add_argument(
        "--out", required=True, metavar="PARAMS.toml", help="parameter file to write"
    )
    racket.add_argument(
        "--model",
        choices=["measured", "constant"],
        default="measured",
        help="measured: all five coefficients (default); constant: the report's k_p, e_r only",
    )
    common.add_params(racket)
    flight_ = fit_sub.add_parser(
        "flight",
        help="k_D and k_M (and the table's e_t and mu) from measured 3-D trajectories",
        description=(
            "Fits k_D, k_M, a spin per trajectory (unless measured) and, when the data "
            'bounce on the table, e_t and mu. FILE: JSON {"trajectories": [{"t": [...], '
            '"p": [[x,y,z],...], "spin": [wx,wy,wz] (optional)}]} in drake_tt\'s frame.'
        ),
    )
    flight_.add_argument("--data", required=True, metavar="FILE", help="trajectories (JSON)")
    flight_.add_argument("--out", metavar="PARAMS.toml", help="parameter file to write")
    flight_.add_argument("--iterations", type=int, default=40, help="at most this many (40)")
    common.add_params(flight_)


def run(args: argparse.Namespace) -> int:
    from drake_tt.core.params import load_params

    params = load_params(args.params)
    if args.what == "racket":
        import dataclasses

        from drake_tt.calibration.racket_fit import (
            Bounces,
            RacketModel,
            fit_racket,
            load_bounces,
            racket_errors,
            racket_toml,
        )

        data = Bounces.concatenate([load_bounces(path) for path in args.data])
        racket = fit_racket(data, params, RacketModel(args.model))
        before = racket_errors(data, params)
        after = racket_errors(data, dataclasses.replace(params, racket=racket))
        header = (
            f"drake-tt fit racket ({args.model} map) on {len(data)} bounces: "
            f"{' '.join(args.data)}\n(x, z) velocity RMSE {after.velocity:.3f} m/s, "
            f"spin RMSE x/y/z {after.spin_x:.1f}/{after.spin_y:.1f}/{after.spin_z:.1f} rad/s"
        )
        common.write_text(args.out, racket_toml(racket, header))
        for name, e in (("before (--params)", before), ("fitted", after)):
            print(
                f"{name:>17}: (x, z) velocity RMSE {e.velocity:.3f} m/s, spin RMSE x/y/z "
                f"{e.spin_x:.1f}/{e.spin_y:.1f}/{e.spin_z:.1f} rad/s"
            )
        print(
            f"fitted: k_p {racket.impulse_coefficient:.4g} kg (slip slope "
            f"{racket.impulse_slip_slope:+.3g} kg s/m), e_r {racket.restitution:.4f} (speed slope "
            f"{racket.restitution_speed_slope:+.4f} s/m), normal spin damping "
            f"{racket.normal_spin_damping:.3f}; wrote {args.out}"
        )
        return 0
    from drake_tt.calibration.flight_fit import fit_flight, flight_toml, load_tracks

    if not 1 <= args.iterations <= 1000:
        raise UsageError(f"--iterations {args.iterations} is outside [1, 1000]")
    tracks = load_tracks(args.data)
    fit = fit_flight(tracks, params, iterations=args.iterations)
    s = fit.summary()
    print(
        f"fit flight: {s['trajectories']} trajectories, {s['bounces']} table bounces, "
        f"{s['iterations']} iterations; position RMSE {1e3 * fit.rms_error:.2f} mm"
    )
    print(f"k_D {s['drag_coefficient']:.4f} 1/m, k_M {s['magnus_coefficient']:.5f}", end="")
    if "table_restitution" in fit.fitted:
        print(f", e_t {s['table_restitution']:.3f}, mu {s['table_friction']:.3f}")
    else:
        print(" (no bounces: e_t and mu kept)")
    if args.out:
        common.write_text(args.out, flight_toml(fit, f"drake-tt fit flight on {args.data}"))
        print(f"wrote {args.out}")
    return 0
