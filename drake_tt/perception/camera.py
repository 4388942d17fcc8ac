"""A ball camera as a Drake system: samples the true ball's position at a fixed rate with
Gaussian noise, a fixed latency and random dropouts (seeded, deterministic).

Defaults (docs/design.md, "The player loop"): 150 Hz, σ = 3 mm per axis, 20 ms latency,
2 % dropouts — in the range the issue asks for (published table-tennis vision systems run
at roughly 100–200 Hz with millimetre noise and tens of milliseconds of delay). The one
figure we could check in a stored copy of its paper: the Tübingen multi-camera tracker
(Gomez-Gonzalez et al., "Reliable Real-Time Ball Tracking for Robot Table Tennis",
Robotics 8(4):90, 2019) reports a mean 3-D error of 0.71 cm with four cameras in its
simulated evaluation. Every value is a field of :class:`CameraConfig`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector, LeafSystem

from drake_tt.perception.records import Record

DETECTION_SIZE = 5  # [capture time, x, y, z, sequence number]


MAX_SEED = 2**32 - 1


def _fmt(value) -> str:
    if isinstance(value, (int, np.integer)) and not isinstance(value, bool):
        return str(value)
    return f"{value:g}" if isinstance(value, (float, np.floating)) else repr(value)


class CameraConfigError(ValueError):
    """A camera setting outside its range. ``parameter`` names the :class:`CameraConfig`
    field; ``value``, ``low``, ``high`` are in the field's units (``unit``)."""

    def __init__(self, parameter: str, value, low: float, high: float, unit: str):
        message = f"{parameter} {_fmt(value)} is outside [{_fmt(low)}, {_fmt(high)}] {unit}"
        super().__init__(message.rstrip())
        self.parameter, self.value, self.low, self.high, self.unit = (
            parameter, value, low, high, unit,
        )  # fmt: skip


@dataclass(frozen=True)
class CameraConfig:
    rate_hz: float = 150.0
    noise_m: float = 0.003  # σ per axis
    latency_s: float = 0.020  # from capture to the detection being available
    dropout: float = 0.02  # probability that a frame yields no detection
    seed: int = 0

    def __post_init__(self):
        # -0.0 passes the range check but numpy refuses a negative-signed scale
        object.__setattr__(self, "noise_m", self.noise_m + 0.0)
        checks = [
            ("rate_hz", self.rate_hz, 10.0, 2000.0, "Hz"),
            ("noise_m", self.noise_m, 0.0, 0.1, "m"),
            ("latency_s", self.latency_s, 0.0, 0.2, "s"),
            ("dropout", self.dropout, 0.0, 0.9, ""),
        ]
        for name, value, lo, hi, unit in checks:
            if not (math.isfinite(value) and lo <= value <= hi):
                raise CameraConfigError(name, value, lo, hi, unit)
        integer = isinstance(self.seed, (int, np.integer)) and not isinstance(self.seed, bool)
        if not integer or not (0 <= self.seed <= MAX_SEED):
            raise CameraConfigError("seed", self.seed, 0, MAX_SEED, "")

    @property
    def period(self) -> float:
        return 1.0 / self.rate_hz


class _FrameDraws:
    """The camera's random draws frame by frame: frame k is dropped, or seen with a
    noise vector. They depend on the seed alone (not on the ball), so they are kept by
    the system, drawn once in frame order, and the state holds only a frame count."""

    def __init__(self, config: CameraConfig):
        self._config = config
        self._rng = np.random.default_rng(config.seed)
        self._frames: list[np.ndarray | None] = []

    def frame(self, k: int) -> np.ndarray | None:
        """None when frame k is dropped, else its noise (3)."""
        c = self._config
        while len(self._frames) <= k:
            seen = self._rng.random() >= c.dropout
            self._frames.append(self._rng.normal(0.0, c.noise_m, 3) if seen else None)
        return self._frames[k]


@dataclass
class _CameraState:
    frames: int  # frames taken so far
    pending: list  # (capture time, position) not yet released
    released: np.ndarray  # the last released detection (DETECTION_SIZE)
    captured: Record  # every detection captured: (time, position, true position)

    def __deepcopy__(self, memo) -> _CameraState:  # Drake copies it every frame
        return _CameraState(self.frames, list(self.pending), self.released.copy(), self.captured)


class BallCamera(LeafSystem):
    """Input ``ball_state`` (9, the simulator's); output ``detection`` (5): the newest
    detection whose latency has passed — [capture time, x, y, z, sequence number], the
    number counting detections from 1 (0 before the first). One frame every period from
    t = 0; each frame is dropped with probability ``dropout``."""

    def __init__(self, config: CameraConfig | None = None):
        super().__init__()
        config = config or CameraConfig()
        self.config = config
        self._draws = _FrameDraws(config)
        self._ball = self.DeclareVectorInputPort("ball_state", 9)
        self._state = self.DeclareAbstractState(AbstractValue.Make(self._initial()))
        self.DeclarePeriodicUnrestrictedUpdateEvent(config.period, 0.0, self._Capture)
        self.DeclareVectorOutputPort(
            "detection", BasicVector(DETECTION_SIZE), self._Output, {self.all_state_ticket()}
        )

    def _initial(self) -> _CameraState:
        return _CameraState(
            frames=0,
            pending=[],
            released=np.zeros(DETECTION_SIZE),
            captured=Record(),
        )

    def _Capture(self, context, state):
        old = context.get_abstract_state(self._state).get_value()
        new = _CameraState(
            frames=old.frames + 1, pending=list(old.pending), released=old.released.copy(),
            captured=old.captured,
        )  # fmt: skip
        t = context.get_time()
        truth = np.asarray(self._ball.Eval(context))[0:3]
        c = self.config
        noise = self._draws.frame(old.frames)
        if noise is not None:
            seen = truth + noise
            new.pending.append((t, seen))
            new.captured = new.captured.append((t, seen.copy(), truth.copy()))
        # Release what has waited out the latency (a hair of slack for float time).
        while new.pending and new.pending[0][0] + c.latency_s <= t + 1e-9:
            capture_time, seen = new.pending.pop(0)
            new.released = np.array([capture_time, *seen, new.released[4] + 1.0])
        state.get_mutable_abstract_state(self._state).set_value(new)

    def _Output(self, context, output):
        output.SetFromVector(context.get_abstract_state(self._state).get_value().released)

    def captured(self, context) -> list:
        """Every detection captured so far: (time, measured position, true position)."""
        return context.get_abstract_state(self._state).get_value().captured.to_list()
