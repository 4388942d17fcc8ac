"""What the fits check: the ranges measured data must lie in before any fitting, and the
reasons a finished fit is not to be trusted (a coefficient at its bound, a residual far
beyond any measurement's noise, data that cannot determine the unknowns).

The input limits are those of the simulator's own ball states (``drake-tt simulate``): a
measurement outside them is not a table-tennis ball, and the forward models overflow long
before a value such as 1e308 is reached.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from enum import Enum

import numpy as np

# Input ranges: the same magnitudes ``drake-tt simulate`` accepts for a ball state, here
# per component.
from drake_tt.core.params import MAX_BALL_SPEED, MAX_DISTANCE, MAX_SPIN, ParameterError  # noqa: F401 (re-exported)

# A 10 m-high lob stays in the air 2 sqrt(2 * 10 / 9.81) = 2.9 s; no flight between two
# contacts lasts longer, so a track spanning more is not one flight (and its forward model
# would cost duration / 2 ms RK4 steps per evaluation).
MAX_TRACK_DURATION = 4.0  # s

# Residuals beyond which a fit does not describe its data. Racket: the shipped rubbers'
# presets miss their own bounces by at most 0.40 m/s ((x, z) velocity) and 23 rad/s (a spin
# component), a racket's own fit by 0.19-0.30 m/s (docs/models.md §2); 2.5x those is no
# longer a map of the bounces. Flight: measured tracks fit to the sensors' noise floor of
# 5-6 mm (docs/models.md §1); an RMS error beyond the ball's radius (20 mm) means the
# trajectories are not flights of this model — the threshold is ``params.ball.radius``.
MAX_RACKET_VELOCITY_RMSE = 1.0  # m/s
MAX_RACKET_SPIN_RMSE = 60.0  # rad/s

# A combination of unknowns whose singular value in the column-normalised Jacobian is
# below this share of the largest changes the residual less than the Jacobian's own
# rounding and finite-difference error (about 1e-8 relative): the data do not determine
# it. Well-posed data sit far above it (the shipped racket files: 0.09–0.12; the test
# flights of tests/test_calibration.py at their fit: 0.024), exactly degenerate data near
# 1e-16.
RANK_TOLERANCE = 1e-6
# A fitted value closer to a bound than this share of its allowed range sits at the bound.
BOUND_TOLERANCE = 1e-4


class Problem(Enum):
    """Why a finished fit is not trustworthy."""

    AT_BOUND = "at_bound"  # a coefficient stopped at the bound of its allowed range
    RESIDUAL = "residual"  # the fitted model misses the data by far more than noise
    UNDETERMINED = "undetermined"  # the data cannot determine some unknowns (rank-deficient)
    NOT_CONVERGED = "not_converged"  # the solver stopped at its iteration limit


@dataclass(frozen=True)
class FitWarning:
    problem: Problem
    message: str  # one line naming the coefficient or the cause


def check_range(values: np.ndarray, limit: float, unit: str, where: Callable[[int], str]) -> None:
    """Raises a one-line :class:`ParameterError` at the first value that is not finite or
    outside [-limit, limit]; ``where(i)`` names the place of ``values.flat[i]``."""
    flat = np.asarray(values, dtype=float).ravel()
    bad = np.flatnonzero(~(np.abs(flat) <= limit))  # NaN fails the comparison too
    if bad.size:
        i = int(bad[0])
        raise ParameterError(
            f"{where(i)}: {flat[i]:.6g} {unit} is outside the allowed range "
            f"[-{limit:g}, {limit:g}] {unit}"
        )


def at_bounds(
    values: np.ndarray, lower: np.ndarray, upper: np.ndarray, names: Sequence[str]
) -> list[FitWarning]:
    """A warning for each value at (within BOUND_TOLERANCE of its range) a bound; values
    whose range is a single point (held, not fitted) are skipped."""
    out = []
    for value, lo, hi, name in zip(values, lower, upper, names, strict=True):
        width = hi - lo
        if not width > 0:
            continue
        for bound, side in ((lo, "lower"), (hi, "upper")):
            if abs(value - bound) <= BOUND_TOLERANCE * width:
                out.append(
                    FitWarning(
                        Problem.AT_BOUND,
                        f"{name} = {value:.6g} sits at its {side} bound {bound:g}: the data "
                        f"pull it outside the allowed range [{lo:g}, {hi:g}]",
                    )
                )
    return out


def undetermined(jacobian: np.ndarray, names: Sequence[str]) -> list[FitWarning]:
    """A warning for each combination of unknowns the data cannot determine: a zero column
    of the Jacobian, or a singular value of the column-normalised Jacobian below
    RANK_TOLERANCE of the largest (the unknowns weighing most in it are named)."""
    J = np.asarray(jacobian, dtype=float)
    norms = np.linalg.norm(J, axis=0)
    out = []
    live = norms > 1e-300 * max(1.0, float(norms.max(initial=0.0)))
    for j in np.flatnonzero(~live):
        out.append(
            FitWarning(
                Problem.UNDETERMINED,
                f"the data cannot determine {names[j]}: the residual does not depend on it",
            )
        )
    cols = np.flatnonzero(live)
    if cols.size == 0:
        return out
    _, s, vt = np.linalg.svd(J[:, cols] / norms[cols], full_matrices=False)
    for k in np.flatnonzero(s < RANK_TOLERANCE * s[0]):
        weights = np.abs(vt[k])
        order = [int(i) for i in np.argsort(-weights) if weights[i] > 0.2]
        which = " and ".join(names[cols[i]] for i in order)
        verb = "separate" if len(order) > 1 else "determine"
        out.append(
            FitWarning(
                Problem.UNDETERMINED,
                f"the data cannot {verb} {which} (rank-deficient: singular value "
                f"{s[k] / s[0]:.1e} of the largest, under {RANK_TOLERANCE:g})",
            )
        )
    return out
