"""The rules of a rally, called from the ball's events alone.

Robot 0 plays at the near end (x < 0), robot 1 at the far end. A rally starts either from
a serve — the server's ball must bounce first on the server's own half, then on the
receiver's — or from a launcher ball, which must bounce on the receiver's half. From then
on each robot in turn must strike the ball after it has bounced once on its half, and its
return must bounce first on the other half (ITTF Handbook 2.5–2.10, without lets: the
simulated ball's run ends when it touches the net).

:func:`call_rally` reads the events in order and returns the shots and the first fault.
A bounce counts on the playing surface: the top or its top edges (an edge ball is good); a
contact with the side or the underside of the top is out. Any table contact after the
receiver's bounce is its second bounce.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

from drake_tt.core.geometry import is_over_table
from drake_tt.core.params import TableGeometry
from drake_tt.sim.events import ContactEvent, EventKind

NEAR, FAR = 0, 1


class Fault(str, enum.Enum):
    """The fault that ends a rally (whose it is: :attr:`RallyCall.fault_by`)."""

    NET = "net"  # the striker's ball touched the net
    OUT = "out"  # the striker's ball reached the floor, or a table contact off the surface
    WRONG_SIDE = "wrong_side"  # the striker's ball bounced first on its own half
    SECOND_BOUNCE = "second_bounce"  # the receiver let the ball bounce a second time
    MISS = "miss"  # the receiver never struck it (it fell to the floor or came to rest)
    VOLLEY = "volley"  # the receiver struck the ball before its bounce
    DOUBLE_HIT = "double_hit"  # the striker struck its own ball again
    SERVE = "serve"  # the serve's first bounce was not on the server's half

    def __str__(self) -> str:
        return self.value


class RallyEnd(str, enum.Enum):
    FAULT = "fault"
    MAX_SHOTS = "max_shots"  # the shots asked for were played, the last one landed legally
    UNDECIDED = "undecided"  # the run ended (its time) before either

    def __str__(self) -> str:
        return self.value


@dataclass(frozen=True)
class CalledShot:
    """One robot's shot: who struck (0 near, 1 far), the racket event and the return's
    first bounce (None: it never bounced on the table's surface)."""

    index: int
    hitter: int
    hit: ContactEvent
    landing: ContactEvent | None = None
    legal: bool | None = None  # None: still in flight when the call was made


@dataclass(frozen=True)
class RallyCall:
    shots: tuple[CalledShot, ...]
    end: RallyEnd
    fault: Fault | None = None
    fault_by: int | None = None  # the robot whose fault it is (the server's for SERVE)
    fault_time: float | None = None
    reason: str = ""


def half_of(x: float) -> int:
    return NEAR if x < 0.0 else FAR


def on_playing_surface(event: ContactEvent, geometry: TableGeometry) -> bool:
    """A table contact on the playing surface: the top or its top edges (ITTF 2.1.3: the
    edges of the top are part of it); the sides and the underside of the top are not. An
    event without the simulator's detail is judged by where its centre is: over the top,
    not below it."""
    if event.detail:
        return event.detail in ("surface", "edge")
    return is_over_table(event.position, geometry) and float(event.position[2]) >= 0.0


def call_rally(
    events,
    geometry: TableGeometry,
    serve: bool = True,
    server: int = FAR,
    max_shots: int | None = None,
) -> RallyCall:
    """The shots and the outcome of a rally's ``events`` (in time order). ``serve``: the
    ball starts as ``server``'s serve (else as a launcher ball from ``server``'s end, to
    bounce on the other half). ``max_shots``: the rally ends, without fault, once that
    many shots have landed legally."""
    shots: list[CalledShot] = []
    striker = server
    stage = "serve" if serve else "bounce"  # what must happen next

    def fault(kind: Fault, by: int, event: ContactEvent, reason: str) -> RallyCall:
        if shots and shots[-1].legal is None and by == shots[-1].hitter:
            landing = event if event.kind == EventKind.TABLE else None
            shots[-1] = _landed(shots[-1], landing, False)
        return RallyCall(tuple(shots), RallyEnd.FAULT, kind, by, event.time, reason)

    for event in events:
        receiver = 1 - striker
        who = "the serve" if not shots else f"robot {striker}'s shot {len(shots) - 1}"
        if event.kind == EventKind.TABLE:
            half = half_of(float(event.position[0]))
            if stage == "strike":  # any table contact now is the ball's second
                return fault(
                    Fault.SECOND_BOUNCE, receiver, event,
                    f"robot {receiver} let the ball bounce a second time",
                )  # fmt: skip
            if not on_playing_surface(event, geometry):
                return fault(
                    Fault.OUT, striker, event, f"{who} struck the table off its playing surface"
                )
            if stage == "serve":
                if half != server:
                    return fault(
                        Fault.SERVE, server, event, "the serve bounced first on the receiver's half"
                    )
                stage = "bounce"
            else:
                if half != receiver:
                    return fault(Fault.WRONG_SIDE, striker, event, f"{who} bounced on its own half")
                stage = "strike"
                if shots:
                    shots[-1] = _landed(shots[-1], event, True)
                    if max_shots is not None and len(shots) >= max_shots:
                        return RallyCall(
                            tuple(shots), RallyEnd.MAX_SHOTS, reason=f"{len(shots)} shots played"
                        )
        elif event.kind == EventKind.RACKET:
            hitter = event.racket if event.racket is not None else NEAR
            if stage == "strike" and hitter == receiver:
                shots.append(CalledShot(len(shots), hitter, event))
                striker, stage = hitter, "bounce"
            elif hitter == striker:
                return fault(
                    Fault.DOUBLE_HIT, hitter, event, f"robot {hitter} struck its own ball again"
                )
            else:
                return fault(
                    Fault.VOLLEY, hitter, event, f"robot {hitter} struck the ball before its bounce"
                )
        elif event.kind == EventKind.NET:
            if stage == "strike":
                return fault(
                    Fault.MISS, receiver, event, f"robot {receiver} let the ball go into the net"
                )
            return fault(Fault.NET, striker, event, f"{who} touched the net")
        elif event.kind in (EventKind.FLOOR, EventKind.REST):
            if stage == "strike":
                return fault(Fault.MISS, receiver, event, f"robot {receiver} never struck the ball")
            return fault(Fault.OUT, striker, event, f"{who} missed the table")
    return RallyCall(tuple(shots), RallyEnd.UNDECIDED, reason="the run ended before a fault")


def _landed(shot: CalledShot, landing: ContactEvent | None, legal: bool) -> CalledShot:
    return CalledShot(shot.index, shot.hitter, shot.hit, landing, legal)
