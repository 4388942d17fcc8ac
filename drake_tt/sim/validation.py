"""Checks of a simulation's inputs against the ranges the simulator resolves."""

from __future__ import annotations

import math

import numpy as np

from drake_tt.core.geometry import disc_distance, net_box, table_top_box
from drake_tt.core.params import MAX_BALL_SPEED, MAX_RACKET_SPEED, MAX_SPIN, Params  # noqa: F401
from drake_tt.sim.contact import TOUCHING
from drake_tt.sim.events import BALL_STATE_SIZE
from drake_tt.sim.racket import RacketState

# A run's trajectory samples (duration x sample rate) are capped; 10^5 samples are ~20 MB
# of JSON.
MAX_SAMPLES = 100_000


def check_magnitude(vector, limit: float, quantity: str, unit: str) -> None:
    """Raises ``ValueError`` naming ``quantity`` when |vector| exceeds ``limit``: the one
    range check of speeds and spins, for the library and the CLI alike."""
    size = math.hypot(*np.asarray(vector, dtype=float))
    if not (math.isfinite(size) and size <= limit):
        raise ValueError(f"{quantity} {size:.6g} {unit} is outside the range [0, {limit:g}] {unit}")


def validate_initial_state(state: np.ndarray, params: Params) -> None:
    """Raises ``ValueError`` when the ball would start inside the table, against or inside
    the net, below the floor, or outside the documented speed and spin ranges.

    A ball may start touching the table: moving into it, it bounces at t = 0; otherwise it
    starts on it (sliding, rolling or at rest)."""
    state = np.asarray(state, dtype=float)
    if state.shape != (BALL_STATE_SIZE,) or not np.all(np.isfinite(state)):
        raise ValueError(f"the ball state must be 9 finite numbers, got {state!r}")
    p = state[0:3]
    r = params.ball.radius
    check_magnitude(state[3:6], MAX_BALL_SPEED, "ball speed", "m/s")
    check_magnitude(state[6:9], MAX_SPIN, "spin", "rad/s")
    if table_top_box(params.geometry).signed_distance(p) < r - TOUCHING:
        raise ValueError(f"position {p.tolist()} puts the ball inside the table (radius {r} m)")
    if net_box(params.geometry).signed_distance(p) <= r:
        raise ValueError(f"position {p.tolist()} puts the ball inside the net (or against it)")
    lowest = params.geometry.floor_height + r
    if p[2] < lowest:
        raise ValueError(
            f"position {p.tolist()} puts the ball below the floor (its centre must be at "
            f"z >= {lowest:g} m; on the floor the run ends at once)"
        )


def validate_racket(racket: RacketState) -> None:
    """Raises ``ValueError`` for a racket faster than :data:`MAX_RACKET_SPEED`."""
    check_magnitude(racket.velocity, MAX_RACKET_SPEED, "racket speed", "m/s")


def validate_racket_start(state: np.ndarray, racket: RacketState, params: Params) -> None:
    """Raises ``ValueError`` naming ``racket`` when the blade at t = 0 passes closer to
    the ball's centre than the ball's radius: the ball would start inside the blade. (A
    ball exactly touching it is struck at t = 0 if it moves into the blade.)"""
    p = np.asarray(state, dtype=float)[0:3]
    r = params.ball.radius
    distance, _, _ = disc_distance(p, racket.position, racket.normal, params.racket.radius)
    if distance < r - TOUCHING:
        raise ValueError(
            f"racket: at t = 0 the blade is {distance * 1e3:.1f} mm from the ball's centre, "
            f"inside the ball; it must be at least {r * 1e3:g} mm (the ball's radius) from it"
        )


def validate_sampling(duration: float, sample_rate: float) -> None:
    """Raises ``ValueError`` unless duration × sample rate is at most :data:`MAX_SAMPLES`."""
    if not (math.isfinite(duration) and duration > 0.0):
        raise ValueError(f"duration must be a positive number of seconds, got {duration!r}")
    if not (math.isfinite(sample_rate) and sample_rate > 0.0):
        raise ValueError(f"sample_rate must be positive, got {sample_rate!r}")
    if duration * sample_rate > MAX_SAMPLES:
        raise ValueError(
            f"duration x sample rate = {duration:.3g} s x {sample_rate:.3g} Hz = "
            f"{duration * sample_rate:.3g} samples is above the limit of {MAX_SAMPLES:,}"
        )
