"""What happens to a simulated ball: the event kinds, the ball's contact modes, and the
events and log the simulator keeps in its Context."""

from __future__ import annotations

import enum
from dataclasses import dataclass

import numpy as np

BALL_STATE_SIZE = 9


class EventKind(str, enum.Enum):
    """What happened to the ball, as reported in events and the CLI's JSON."""

    TABLE = "table"  # a bounce on the table (detail: surface, edge, side, underside)
    RACKET = "racket"  # a bounce on the racket (detail: front, back, rim)
    ROLL = "roll"  # the ball stays on the table (detail: sliding, rolling)
    LEAVE = "leave"  # the ball leaves the table it was on (detail: edge, lift)
    NET = "net"  # the ball touched the net; ends the run
    FLOOR = "floor"  # the ball reached the floor; ends the run
    REST = "rest"  # the ball came to rest on the table; ends the run

    def __str__(self) -> str:
        return self.value


class BallMode(str, enum.Enum):
    FLIGHT = "flight"
    SLIDING = "sliding"  # on the table, its contact point slipping (Coulomb friction)
    ROLLING = "rolling"  # on the table, its contact point at rest
    ENDED = "ended"  # after a net, floor or rest event: the run is over, the ball stays put

    def __str__(self) -> str:
        return self.value


END_KINDS = (EventKind.NET, EventKind.FLOOR, EventKind.REST)


@dataclass(frozen=True)
class ContactEvent:
    """One event of the ball, with the ball's state just before and just after it.

    ``detail`` says where or how: for a table bounce "surface", "edge", "side" or
    "underside"; for the racket "front", "back" or "rim"; for ``roll`` "sliding" or
    "rolling"; for ``leave`` "edge" or "lift"; empty for net, floor and rest (which end
    the run).
    """

    kind: EventKind
    time: float  # s
    position: np.ndarray  # ball centre, m
    velocity_before: np.ndarray
    velocity_after: np.ndarray
    spin_before: np.ndarray
    spin_after: np.ndarray
    detail: str = ""
    # Which racket struck (a simulator with several: its input's index); None otherwise.
    racket: int | None = None

    def as_dict(self) -> dict:
        extra = {} if self.racket is None else {"racket": self.racket}
        return {
            "kind": self.kind.value,
            "detail": self.detail,
            "time": self.time,
            "position": self.position.tolist(),
            "velocity_before": self.velocity_before.tolist(),
            "velocity_after": self.velocity_after.tolist(),
            "spin_before": self.spin_before.tolist(),
            "spin_after": self.spin_after.tolist(),
            **extra,
        }


@dataclass(frozen=True)
class BallLog:
    """The simulator's abstract state: the ball's mode, the slip direction a sliding
    ball started with (its rolling witness), and every event so far."""

    mode: BallMode = BallMode.FLIGHT
    slip_direction: tuple[float, float, float] = (0.0, 0.0, 0.0)
    events: tuple[ContactEvent, ...] = ()


def contact_event(kind, time, p, v_before, v_after, w_before, w_after, detail="") -> ContactEvent:
    return ContactEvent(
        kind=kind,
        time=float(time),
        position=np.array(p, dtype=float),
        velocity_before=np.array(v_before, dtype=float),
        velocity_after=np.array(v_after, dtype=float),
        spin_before=np.array(w_before, dtype=float),
        spin_after=np.array(w_after, dtype=float),
        detail=detail,
    )


class SimulationError(RuntimeError):
    """The simulation broke one of its own invariants (a bug, never bad input)."""
