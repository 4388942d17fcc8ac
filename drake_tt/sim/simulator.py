"""The ball simulator: a Drake ``LeafSystem`` with witness functions for every contact.

The ball flies by eq. 1 (:func:`drake_tt.core.physics.flight_acceleration`) as continuous
state. Witness functions find each contact to within ~10 ns (Drake isolates witness zeros
to 1 % of the context's accuracy) and unrestricted-update events apply the reset maps of
:mod:`drake_tt.core.physics`.

Besides flight the ball has two contact modes on the table (``docs/design.md`` §3): a
bounce whose normal speed after the reset is below :data:`CONTACT_SPEED` (or restitution
0) leaves the ball *on* the table, sliding with Coulomb friction until its contact point
stops slipping, then rolling. In contact the ball is held at distance r from the table
(over the playing surface p_z = r, v_z = 0; past an edge it pivots about the edge) and
leaves when the normal force it needs falls to zero. A rolling ball slower than
:data:`REST_SPEED` on the surface is at rest and ends the run.

The simulator's mode and its contact log live in the Context (abstract state), so one
diagram can be simulated many times, or in parallel from cloned contexts.

This module is the simulator's public face; the parts live in

- :mod:`drake_tt.sim.events`: event kinds, contact modes, events and the log;
- :mod:`drake_tt.sim.racket`: the racket's state vector, a constant-velocity racket;
- :mod:`drake_tt.sim.contact`: the table contact (dynamics on the table, reset maps);
- :mod:`drake_tt.sim.ball_system`: the ``LeafSystem`` with its witnesses and events;
- :mod:`drake_tt.sim.validation`: the input ranges and their checks;
- :mod:`drake_tt.sim.runs`: :func:`simulate_ball` and the :class:`BallRun` it returns.
"""

from __future__ import annotations

from drake_tt.sim.ball_system import BallSimulator
from drake_tt.sim.contact import CONTACT_SPEED, REST_SPEED, TableContact
from drake_tt.sim.events import (
    BALL_STATE_SIZE,
    END_KINDS,
    BallLog,
    BallMode,
    ContactEvent,
    EventKind,
    SimulationError,
)
from drake_tt.sim.racket import RACKET_STATE_SIZE, ConstantVelocityRacket, RacketState
from drake_tt.sim.runs import (
    DEFAULT_ACCURACY,
    DEFAULT_MAX_STEP,
    BallRun,
    collect_ball_run,
    resolving_max_step,
    simulate_ball,
)
from drake_tt.sim.validation import (
    MAX_BALL_SPEED,
    MAX_RACKET_SPEED,
    MAX_SAMPLES,
    MAX_SPIN,
    check_magnitude,
    validate_initial_state,
    validate_racket,
    validate_racket_start,
    validate_sampling,
)

__all__ = [
    "BALL_STATE_SIZE",
    "CONTACT_SPEED",
    "DEFAULT_ACCURACY",
    "DEFAULT_MAX_STEP",
    "END_KINDS",
    "MAX_BALL_SPEED",
    "MAX_RACKET_SPEED",
    "MAX_SAMPLES",
    "MAX_SPIN",
    "RACKET_STATE_SIZE",
    "REST_SPEED",
    "BallLog",
    "BallMode",
    "BallRun",
    "BallSimulator",
    "ConstantVelocityRacket",
    "ContactEvent",
    "EventKind",
    "RacketState",
    "SimulationError",
    "TableContact",
    "check_magnitude",
    "collect_ball_run",
    "resolving_max_step",
    "simulate_ball",
    "validate_initial_state",
    "validate_racket",
    "validate_racket_start",
    "validate_sampling",
]
