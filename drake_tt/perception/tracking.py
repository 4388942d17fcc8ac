"""The estimator of a rally: one incoming ball after another, from the camera alone.

In a rally the ball comes back: struck by the other robot it turns towards us, struck by
us it goes away. :class:`TrackingEstimator` is the player's :class:`BallEstimator` with a
track gate in front of it, working on the raw detections (in the robot's own frame, where
it stands at x < 0):

- the ball's speed along x is the slope of a line through the last
  :data:`TRACK_WINDOW` detections (at σ = 3 mm and 150 Hz its noise is ≈ 0.1 m/s);
- when it falls below −v_gate after the ball was going away (or at the start) a new
  track starts: a fresh filter, fed from the next detection on;
- above +v_gate the ball is going away and the filter is fed no more;
- v_gate is :data:`INCOMING_SPEED`, or :data:`GATE_SIGMAS` σ of the slope for a camera
  so noisy that this is more (σ above 7 mm at 150 Hz), so that noise alone never
  turns the gate;
- a bounce on the far half (a serve's first, on the server's side) starts a new track just
  after it, so that every track's first table contact ahead is on our half, the contact
  sequence the planner plans for.

Output ``track`` (1): the current track's number (0 before the first); the planner starts
afresh on each new one.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass, field

import numpy as np
from pydrake.systems.framework import BasicVector

from drake_tt.perception.estimator import BallEstimator, BallFilter, _EstimatorState
from drake_tt.perception.records import Record

TRACK_WINDOW = 6  # detections in the line whose slope is the ball's speed along x
INCOMING_SPEED = 1.5  # m/s along x: towards us below −this, away above +this
GATE_SIGMAS = 6.0  # a noisier camera's gate: this many σ of the slope, when above it


@dataclass
class _TrackState(_EstimatorState):
    track: int = 0
    incoming: bool = False  # the current track is being fed
    window: tuple = ()  # the last TRACK_WINDOW raw (time, x)
    starts: Record = field(default_factory=Record)  # (track, time) of each track's start

    def __deepcopy__(self, memo) -> _TrackState:
        return _TrackState(
            copy.deepcopy(self.filter), self.last_sequence, self.history, self.track,
            self.incoming, self.window, self.starts,
        )  # fmt: skip


def gate_speed(noise_m: float, period_s: float) -> float:
    """The gate's speed (m/s): :data:`INCOMING_SPEED`, or :data:`GATE_SIGMAS` σ of the
    line's slope when that is more (σ / (Δt √Σk²), Σ over the window's offsets k from its
    middle)."""
    k = np.arange(TRACK_WINDOW) - 0.5 * (TRACK_WINDOW - 1)
    sigma = noise_m / (period_s * math.sqrt(float(k @ k)))
    return max(INCOMING_SPEED, GATE_SIGMAS * sigma)


def slope(window) -> float | None:
    """The least-squares slope of x over time through ``window`` ((t, x) pairs)."""
    if len(window) < TRACK_WINDOW:
        return None
    t = np.array([w[0] for w in window])
    x = np.array([w[1] for w in window])
    t = t - t.mean()
    denominator = float(t @ t)
    return float(t @ (x - x.mean()) / denominator) if denominator > 0.0 else None


class TrackingEstimator(BallEstimator):
    """:class:`BallEstimator` that follows one incoming ball at a time (module doc).
    Extra output ``track`` (1)."""

    def __init__(self, params, camera, config=None):
        super().__init__(params, camera, config)
        self.gate = gate_speed(camera.noise_m, camera.period)
        self.DeclareVectorOutputPort(
            "track", BasicVector(1), self._Track, {self.all_state_ticket()}
        )

    def _initial_state(self, ball_filter: BallFilter) -> _TrackState:
        return _TrackState(ball_filter)

    def _fresh(self) -> BallFilter:
        return BallFilter(self.params, self.camera.noise_m, self.config)

    def _Update(self, context, state):
        old = context.get_abstract_state(self._state).get_value()
        detection = np.asarray(self._detection.Eval(context))
        if detection[4] <= old.last_sequence:
            return
        t, position = float(detection[0]), detection[1:4]
        window = (*old.window[-(TRACK_WINDOW - 1) :], (t, float(position[0])))
        speed = slope(window)
        track, incoming, starts = old.track, old.incoming, old.starts
        new_filter = old.filter
        if speed is not None and speed < -self.gate and not incoming:
            track, incoming, new_filter = track + 1, True, self._fresh()
            starts = starts.append((track, t))
        elif speed is not None and speed > self.gate:
            incoming = False
        elif incoming:
            new_filter = copy.deepcopy(old.filter)
            was_bounced = new_filter.bounced
            new_filter.add(t, position, processed_at=context.get_time())
            if new_filter.bounced and not was_bounced and new_filter.mean[0] > 0.0:
                # The bounce was on the far half: a serve's. Start again after it.
                track, new_filter = track + 1, self._fresh()
                starts = starts.append((track, t))
        history = old.history
        if incoming and new_filter.ready and new_filter is not old.filter:
            history = history.append((new_filter.time, new_filter.mean.copy(), new_filter.std()))
        new = _TrackState(new_filter, float(detection[4]), history, track, incoming, window, starts)
        state.get_mutable_abstract_state(self._state).set_value(new)

    def _Track(self, context, output):
        output.SetFromVector([float(context.get_abstract_state(self._state).get_value().track)])

    def starts(self, context) -> list:
        """(track, time) of each track's start."""
        return context.get_abstract_state(self._state).get_value().starts.to_list()
