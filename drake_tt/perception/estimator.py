"""The ball's state [p, v, ω] from camera positions alone: an extended Kalman filter on the
project's own flight model, through the table bounce, with latency compensation.

Why an EKF: the flight model and its Jacobian are already compiled
(:mod:`drake_tt.core.flight_kernels`: one RK4 step with ∂x⁺/∂x costs microseconds), the
state is 9-dimensional and the measurement linear, so an update is a few 9 × 9 products
(measured in tests/test_perception.py and the README) and the filter keeps up with any
camera rate. Spin is not measured: it enters through the Magnus term's curvature of the
path and through the bounce, whose friction couples spin and velocity — the filter's
Jacobians carry both, the bounce with its saltation matrix (the reset's Jacobian corrected
for the bounce time's own dependence on the state). docs/design.md, "The player loop",
compares it with the truth on synthetic trajectories.

The filter works on detection times: each detection is processed at its capture time, so
a fixed latency only delays the estimate's availability, not its accuracy; the planner
predicts from the estimate's time.

Re-anchored by a batch fit (``FilterConfig.method``, default ``"batch_anchor"``): every
10 detections and just after the bounce, a least-squares fit of the flight model to the
last 150 detections (:mod:`drake_tt.perception.batch`), the maximum-likelihood estimate the
filter only approximates (it linearises about a running mean that starts without spin, and
its process noise forgets evidence), replaces the mean and covariance.

The fit's thinking is charged in simulated time, as the player charges its plans: a fit
started at the detection processed at s (the context's time, capture + the camera's
latency) is used at the first detection processed at or after s + Δ, Δ its measured wall
time plus that of replaying (EKF predict and update) the detections captured since its
last one on its state (``FilterConfig.fit_compute_s`` fixes Δ instead; 0 is the former
immediate anchoring, to the bit). Meanwhile the EKF goes on alone; at most one fit is in
flight.

``python -m benchmarks.spin_estimators`` (identical detections, σ = 3 mm, 150 Hz, 10
seeds, each processed at capture + 20 ms; a loaded machine): measured Δ median 1.5-2.6 ms,
p99 4.7-5.7 ms, max 6.2 ms, under the 6.7 ms frame, so each fit was used at the next
detection with one replayed (0.085 ms median); from there on the estimate is the immediate
anchoring's, only the frames that start a fit differ (5 of 98 instants moved, by ≤ 1.3
rad/s). A Δ past a frame (heavier load) delays the fit one frame more. Spin error at the
hit, mean / worst: topspin 5.7 % / 12.5 % against the EKF's 7.4 % / 17.2 %, backspin
16.3 % / 22.8 % against 17.7 % / 38.3 % (of the 58.6 rad/s it keeps after the bounce),
sidespin 6.0 % / 11.4 % against 8.4 % / 15.7 %; the velocity error at the hit halved. A
fixed 50 ms budget (a loaded or cold machine's fit) moves these by ≤ 0.1 point (8
detections replayed, 0.57 ms median). The cost: 0.08 ms median per frame as the EKF's,
~3 ms on the frames that start a fit (p99 3.2-3.8 ms on the shared 2-core machine), each
capped at 12 predicted flights of at most 150 detections, plus the replay (one EKF step
per detection since the fit's last) on the frame that uses it.
"""

from __future__ import annotations

import copy
import enum
import math
import time
from dataclasses import dataclass, field

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector, LeafSystem

from drake_tt.core import flight
from drake_tt.core import flight_kernels as kernels
from drake_tt.core.params import Params
from drake_tt.perception.batch import BatchConfig, BatchFit, fit_flight, propagate
from drake_tt.perception.batch import step_through_bounce as _step_through_bounce
from drake_tt.perception.camera import CameraConfig
from drake_tt.perception.records import Record

ESTIMATE_SIZE = 21  # [time, mean (9), std (9), bounced, detections used]


class EstimatorMethod(enum.Enum):
    """How :class:`BallFilter` turns detections into its estimate."""

    EKF = "ekf"  # the EKF alone, started from a gravity-only line fit
    BATCH_START = "batch_start"  # the EKF started from a batch fit (drag and spin) instead
    # The EKF, re-anchored every ``anchor_every`` detections (and at the first ones after
    # the bounce) by a batch fit over its last ``batch_window`` detections
    BATCH_ANCHOR = "batch_anchor"


class FilterConfigError(ValueError):
    """A :class:`FilterConfig` field outside its range (``parameter``, ``value``)."""

    def __init__(self, parameter: str, value, allowed: str):
        super().__init__(f"{parameter} {value!r} is outside {allowed}")
        self.parameter, self.value = parameter, value


@dataclass(frozen=True)
class FilterConfig:
    init_detections: int = 6  # detections fitted (constant gravity) to start the filter
    spin_prior_rad_s: float = 100.0  # σ of each spin component before any evidence
    velocity_inflation: float = 4.0  # the start's velocity covariance, times its LS value
    accel_noise: float = 0.05  # m/s² /√Hz: unmodelled forces on the velocity
    spin_noise: float = 2.0  # rad/s /√s: spin random walk
    max_step: float = 1.0 / 300.0  # s, the longest RK4 step of a prediction
    gate: float = 25.0  # squared Mahalanobis distance beyond which a detection is an outlier
    # The least measurement noise the filter assumes (m), in its start and its updates:
    # with the camera's σ = 0 it must still absorb its own model's errors (the start
    # ignores drag); with a 10 µm floor, 19 of 30 shots were returned at σ = 0, against
    # 28 at σ = 1 mm.
    min_noise_m: float = 5e-4
    method: EstimatorMethod | str = EstimatorMethod.BATCH_ANCHOR
    anchor_every: int = 10  # detections between batch re-anchors (BATCH_ANCHOR)
    anchor_after_bounce: int = 3  # a re-anchor this many detections after the bounce
    batch_window: int = 150  # the most recent detections a batch fit holds (1 s at 150 Hz)
    # A fit whose Σ(residual/σ)² per degree of freedom exceeds this is refused (the
    # model no longer explains the detections, e.g. after the racket's hit), and the
    # filter stops re-anchoring.
    max_chi2_per_dof: float = 4.0
    # The fits' settings; a re-anchor starts from the previous fit and is capped at
    # 12 predicted flights (~12 ms at 150 detections on a loaded machine)
    batch: BatchConfig = field(default_factory=lambda: BatchConfig(max_evaluations=12))
    # The simulated time a batch fit (and the replay of the detections that came while it
    # ran) takes before its result may replace the filter's: None charges each fit its
    # measured wall time and the replay its own; a number charges every fit that budget
    # (reproducible; 0 = the result at the detection that started it).
    fit_compute_s: float | None = None

    def __post_init__(self):
        try:
            object.__setattr__(self, "method", EstimatorMethod(self.method))
        except ValueError:
            allowed = ", ".join(repr(m.value) for m in EstimatorMethod)
            raise FilterConfigError("method", self.method, f"{{{allowed}}}") from None
        for name, low in (("anchor_every", 1), ("anchor_after_bounce", 1),
                          ("batch_window", 3), ("init_detections", 3)):  # fmt: skip
            value = getattr(self, name)
            if not (isinstance(value, int) and value >= low):
                raise FilterConfigError(name, value, f"[{low}, ∞) detections")
        budget = self.fit_compute_s
        if budget is not None and not (
            isinstance(budget, (int, float)) and math.isfinite(budget) and 0.0 <= budget <= 1.0
        ):
            raise FilterConfigError("fit_compute_s", budget, "[0, 1] s or None (measured)")


class FitPurpose(enum.Enum):
    """What a batch fit in flight is for."""

    START = "start"  # the filter's start (refused: the line's start stays, anchoring goes on)
    ANCHOR = "anchor"  # a re-anchor (refused: the re-anchoring stops)


@dataclass
class PendingFit:
    """A batch fit in flight: started from the accepted detections up to capture time
    ``trigger_time``, at the simulated time ``triggered_at`` that detection was processed;
    its result may be used from ``ready_at`` = ``triggered_at`` + Δ on. Meanwhile the
    detections processed after the trigger are kept in ``buffer`` (capture time,
    position, accepted by the running EKF); once the fit is available they are replayed
    from its state into ``replica``, whose own measured cost is added to ``ready_at``
    when the fit's budget is measured."""

    fit: BatchFit
    purpose: FitPurpose
    trigger_time: float
    triggered_at: float
    ready_at: float
    charged_s: float  # Δ charged so far (the fit's, then the replay's)
    used: int  # the filter's counts and bounce flag at the trigger
    rejected: int
    bounced: bool
    buffer: Record = field(default_factory=Record)
    replica: BallFilter | None = None  # the fit's state + the buffer replayed so far
    replayed: int = 0  # buffer entries replayed into ``replica``
    replica_accepted: tuple = ()  # (time, position) of the replayed ones it accepted
    last_accepted: bool = False  # whether the replica accepted the last replayed one
    replay_time_s: float = 0.0

    def copy(self) -> PendingFit:
        new = copy.copy(self)
        if self.replica is not None:
            new.replica = copy.deepcopy(self.replica)
        return new


@dataclass(frozen=True)
class AppliedFit:
    """One fit's outcome (:attr:`BallFilter.fit_log`): when it was started and when its
    result reached the estimate (simulated times), the Δ charged, the detections replayed
    after it, and whether it was accepted."""

    fit: BatchFit
    purpose: FitPurpose
    trigger_time: float  # capture time of the last detection it fitted
    triggered_at: float  # simulated time that detection was processed
    applied_at: float  # simulated time of the detection at which the result was used
    charged_s: float
    replayed: int
    replay_time_s: float
    accepted: bool


@dataclass
class BallFilter:
    """The filter's numbers: time, mean, covariance; plain numpy (testable alone).

    With :attr:`EstimatorMethod.BATCH_ANCHOR` it keeps the detections it accepted (a
    :class:`Record`, shared between Drake's copies) and, every ``anchor_every`` of them
    and just after the bounce, starts a batch fit
    (:func:`drake_tt.perception.batch.fit_flight`) over the last ``batch_window``: the
    fit, warm-started from the previous one, costs a few ms on the frames where it runs
    (``fit_time_s`` adds them up), the EKF's update the others.

    Thinking is not free: a fit started at the detection processed at simulated time s
    replaces nothing before s + Δ (``FilterConfig.fit_compute_s``; by default its measured
    wall time). Until then the EKF goes on with the new detections; at the first detection
    processed at or after s + Δ the filter takes the fit's state at its last detection and
    replays (EKF predict and update) the detections captured since, so the estimate is the
    fit plus the newer detections. At most one fit is in flight; one that falls due
    meanwhile starts at the first accepted detection after the previous one's result was
    used. Budget 0 is the immediate anchoring (the fit's state at the detection that
    started it)."""

    params: Params
    noise_m: float
    config: FilterConfig = field(default_factory=FilterConfig)
    time: float = math.nan
    mean: np.ndarray | None = None
    covariance: np.ndarray | None = None
    bounced: bool = False
    used: int = 0
    rejected: int = 0
    _start: list = field(default_factory=list)
    _detections: Record = field(default_factory=Record)  # accepted (time, position)
    _anchor: tuple | None = None  # the last accepted fit's (start time, start state)
    _since_anchor: int = 0
    _bounce_used: int | None = None  # detections used when the bounce was first seen
    _anchored_after_bounce: bool = False
    anchoring: bool = True  # False once a fit was refused (the model no longer holds)
    fits: int = 0  # batch fits run
    fits_refused: int = 0
    fit_time_s: float = 0.0  # their total wall time
    last_fit: BatchFit | None = None
    _due: bool = False  # a re-anchor has fallen due (waits while a fit is in flight)
    pending: PendingFit | None = None  # the fit in flight
    fit_log: Record = field(default_factory=Record)  # AppliedFit of each fit's outcome
    replay_time_s: float = 0.0  # the replays' total wall time

    def __deepcopy__(self, memo) -> BallFilter:
        # Drake copies the estimator's state on every update: share what never changes
        # (the parameters, the configuration, the records and the fits), copy the rest.
        return BallFilter(
            self.params, self.noise_m, self.config, self.time,
            None if self.mean is None else self.mean.copy(),
            None if self.covariance is None else self.covariance.copy(),
            self.bounced, self.used, self.rejected, list(self._start), self._detections,
            self._anchor, self._since_anchor, self._bounce_used, self._anchored_after_bounce,
            self.anchoring, self.fits, self.fits_refused, self.fit_time_s, self.last_fit,
            self._due, None if self.pending is None else self.pending.copy(), self.fit_log,
            self.replay_time_s,
        )  # fmt: skip

    @property
    def ready(self) -> bool:
        return self.mean is not None

    def std(self) -> np.ndarray:
        return np.sqrt(np.diag(self.covariance)) if self.ready else np.full(9, np.inf)

    @property
    def _batch(self) -> bool:
        return self.config.method is not EstimatorMethod.EKF

    # -- start ---------------------------------------------------------------------------

    def add(self, t: float, position: np.ndarray, processed_at: float | None = None) -> None:
        """Processes one detection: capture time t, measured position, and the simulated
        time it is processed at (default t: no latency), on which the batch fits'
        availability is judged."""
        position = np.asarray(position, dtype=float)
        s = float(t) if processed_at is None else float(processed_at)
        if not self.ready:
            self._start.append((t, position))
            if self._batch:
                self._detections = self._detections.append((float(t), position))
            if len(self._start) >= self.config.init_detections:
                self._initialise_line()
                if self._batch:
                    self._trigger(FitPurpose.START, s)
            return
        self.predict(t)
        accepted = self._update(position)
        if not self._batch:
            return
        if self.pending is not None:
            self.pending.buffer = self.pending.buffer.append((float(t), position, accepted))
            accepted = self._collect(s)
        elif accepted:
            self._detections = self._detections.append((float(t), position))
        if accepted and self.config.method is EstimatorMethod.BATCH_ANCHOR:
            self._maybe_anchor(s)

    def _initialise_line(self) -> None:
        """Position and velocity at the last start detection by least squares under
        gravity alone; spin 0 with a wide prior."""
        times = np.array([t for t, _ in self._start])
        P = np.array([p for _, p in self._start])
        t0 = times[-1]
        dt = times - t0
        A = np.stack([np.ones_like(dt), dt], axis=1)
        gravity = np.array([0.0, 0.0, -self.params.gravity])
        target = P - 0.5 * dt[:, None] ** 2 * gravity[None, :]
        coefficients, *_ = np.linalg.lstsq(A, target, rcond=None)
        noise = max(self.noise_m, self.config.min_noise_m)
        cov = noise**2 * np.linalg.inv(A.T @ A)
        self.time = float(t0)
        self.mean = np.concatenate([coefficients[0], coefficients[1], np.zeros(3)])
        C = np.zeros((9, 9))
        for axis in range(3):
            C[axis, axis] = cov[0, 0]
            C[3 + axis, 3 + axis] = cov[1, 1] * self.config.velocity_inflation
            C[axis, 3 + axis] = C[3 + axis, axis] = cov[0, 1]
        C[6:9, 6:9] = np.eye(3) * self.config.spin_prior_rad_s**2
        self.covariance = C
        self.used = len(self._start)

    # -- prediction and update -----------------------------------------------------------

    def predict(self, t: float) -> None:
        """Mean and covariance carried from the filter's time to t (t ≥ its time)."""
        remaining = t - self.time
        if remaining <= 0.0:
            return
        steps = max(1, int(math.ceil(remaining / self.config.max_step - 1e-9)))
        h = remaining / steps
        for _ in range(steps):
            self._step(h)
        self.time = t

    def _step(self, h: float) -> None:
        k_d, k_m, beta, g = flight._constants(self.params)
        x = self.mean
        x_next, Phi, _ = kernels.rk4_step_sensitivities(x, h, k_d, k_m, beta, g)
        r = self.params.ball.radius
        if x[2] > r >= x_next[2] and x[5] < 0.0 and self._over_table(x_next):
            x_next, Phi = self._through_bounce(x, h)
        Q = np.zeros((9, 9))
        Q[3:6, 3:6] = np.eye(3) * self.config.accel_noise**2 * h
        Q[6:9, 6:9] = np.eye(3) * self.config.spin_noise**2 * h
        self.mean = x_next
        self.covariance = Phi @ self.covariance @ Phi.T + Q

    def _over_table(self, x: np.ndarray) -> bool:
        geometry = self.params.geometry
        return abs(x[0]) <= geometry.half_length and abs(x[1]) <= geometry.half_width

    def _through_bounce(self, x: np.ndarray, h: float):
        """The step across the table (:func:`drake_tt.perception.batch.step_through_bounce`:
        to the contact, the bounce map with its saltation matrix, the rest of the step)."""
        x_next, Phi, _ = _step_through_bounce(x, h, self.params)
        self.bounced = True
        return x_next, Phi

    def _update(self, position: np.ndarray) -> bool:
        H = np.zeros((3, 9))
        H[:, 0:3] = np.eye(3)
        R = np.eye(3) * max(self.noise_m, self.config.min_noise_m) ** 2
        innovation = position - self.mean[0:3]
        S = self.covariance[0:3, 0:3] + R
        if innovation @ np.linalg.solve(S, innovation) > self.config.gate:
            self.rejected += 1
            return False
        K = self.covariance[:, 0:3] @ np.linalg.inv(S)
        self.mean = self.mean + K @ innovation
        I_KH = np.eye(9) - K @ H
        self.covariance = I_KH @ self.covariance @ I_KH.T + K @ R @ K.T  # Joseph form
        self.used += 1
        return True

    # -- batch fits: started, charged, applied ---------------------------------------------

    def _fit(self, detections, guess) -> BatchFit:
        times = np.array([t for t, *_ in detections])
        positions = np.array([p for _, p, *_ in detections])
        fit = fit_flight(times, positions, self.noise_m, self.params, self.config.batch, guess)
        self.fits += 1
        self.fit_time_s += fit.wall_time_s
        self.last_fit = fit
        return fit

    def _acceptable(self, fit: BatchFit) -> bool:
        dof = 3 * fit.detections - 9
        good = dof > 0 and math.isfinite(fit.chi2) and np.all(np.isfinite(fit.state))
        good = good and fit.chi2 / dof <= self.config.max_chi2_per_dof
        if not good:
            self.fits_refused += 1
        return bool(good)

    def _maybe_anchor(self, processed_at: float) -> None:
        """Called on each accepted detection: a re-anchor falls due every ``anchor_every``
        of them and once ``anchor_after_bounce`` after the bounce; it starts at once unless
        a fit is in flight."""
        if not self.anchoring:
            return
        self._since_anchor += 1
        if self._since_anchor >= self.config.anchor_every:
            self._due = True
        if self.bounced and self._bounce_used is None:
            self._bounce_used = self.used
        if (
            self._bounce_used is not None
            and not self._anchored_after_bounce
            and self.used - self._bounce_used >= self.config.anchor_after_bounce
        ):
            self._due = self._anchored_after_bounce = True
        if self._due and self.pending is None:
            self._trigger(FitPurpose.ANCHOR, processed_at)

    def _trigger(self, purpose: FitPurpose, processed_at: float) -> None:
        """Starts a fit of the detections up to the filter's time (the last one accepted,
        processed at ``processed_at``): the start's, or the last ``batch_window``
        accepted, warm-started from the previous fit. Its result waits for its Δ."""
        self._since_anchor, self._due = 0, False
        guess = None
        if purpose is FitPurpose.START:
            window = self._start
        else:
            window = self._detections.to_list()[-self.config.batch_window :]
            if self._anchor is not None:
                start_time, start_state = self._anchor
                first = window[0][0]
                if first == start_time:
                    guess = start_state
                elif first > start_time:
                    guess = propagate(start_state, start_time, np.array([first]), self.params,
                                      self.config.batch.max_step).states[0]  # fmt: skip
        fit = self._fit(window, guess)
        budget = self.config.fit_compute_s
        charged = fit.wall_time_s if budget is None else float(budget)
        self.pending = PendingFit(
            fit, purpose, self.time, processed_at, processed_at + charged, charged,
            self.used, self.rejected, self.bounced,
        )  # fmt: skip
        self._collect(processed_at)

    def _collect(self, processed_at: float) -> bool:
        """At a detection processed at ``processed_at`` (already in the running EKF and
        the buffer): uses the fit in flight if its Δ has passed. Returns whether the
        current detection is accepted by the state the filter now holds."""
        p = self.pending
        running = bool(p.buffer.to_list()[-1][2]) if len(p.buffer) else True
        if processed_at < p.ready_at:
            return running
        if p.replica is None:  # the fit's result has just become available
            fit = p.fit
            if not self._acceptable(fit) or abs(fit.time - p.trigger_time) > 1e-9:
                self._refuse(p, processed_at)
                return running
            p.replica = BallFilter(
                self.params, self.noise_m, self.config, fit.time, fit.state.copy(),
                fit.covariance.copy(), p.bounced or fit.bounced, p.used, p.rejected,
            )  # fmt: skip
        started = time.perf_counter()
        accepted = list(p.replica_accepted)
        for t, position, _ in p.buffer.to_list()[p.replayed :]:
            p.replica.predict(t)
            p.last_accepted = p.replica._update(position)
            if p.last_accepted:
                accepted.append((t, position))
        p.replica_accepted = tuple(accepted)
        p.replayed = len(p.buffer)
        spent = time.perf_counter() - started
        p.replay_time_s += spent
        self.replay_time_s += spent
        if self.config.fit_compute_s is None:  # the replay is the fit's work too
            p.ready_at += spent
            p.charged_s += spent
        if processed_at < p.ready_at:
            return running
        r = p.replica
        self.time, self.mean, self.covariance = r.time, r.mean, r.covariance
        self.bounced, self.used, self.rejected = r.bounced, r.used, r.rejected
        for item in p.replica_accepted:
            self._detections = self._detections.append(item)
        self._anchor = (p.fit.start_time, p.fit.start_state)
        self._log(p, processed_at, True)
        self.pending = None
        return p.last_accepted if len(p.buffer) else True

    def _refuse(self, p: PendingFit, processed_at: float) -> None:
        """A refused fit: the running EKF's state stays, with the detections it accepted
        meanwhile; a refused re-anchor stops the re-anchoring."""
        for t, position, ok in p.buffer.to_list():
            if ok:
                self._detections = self._detections.append((t, position))
        if p.purpose is FitPurpose.ANCHOR:
            self.anchoring = False
        self._log(p, processed_at, False)
        self.pending = None

    def _log(self, p: PendingFit, processed_at: float, accepted: bool) -> None:
        self.fit_log = self.fit_log.append(AppliedFit(
            p.fit, p.purpose, p.trigger_time, p.triggered_at, processed_at, p.charged_s,
            p.replayed, p.replay_time_s, accepted,
        ))  # fmt: skip

    def vector(self) -> np.ndarray:
        """[time, mean, std, bounced, detections used] (ESTIMATE_SIZE)."""
        if not self.ready:
            return np.concatenate([[self.time if math.isfinite(self.time) else 0.0],
                                   np.zeros(9), np.full(9, 1e9), [0.0, 0.0]])  # fmt: skip
        return np.concatenate(
            [[self.time], self.mean, self.std(), [float(self.bounced), float(self.used)]]
        )


@dataclass
class _EstimatorState:
    filter: BallFilter
    last_sequence: float = 0.0
    history: Record = field(default_factory=Record)  # (time, mean, std) after each update

    def __deepcopy__(self, memo) -> _EstimatorState:  # Drake copies it every frame
        return _EstimatorState(copy.deepcopy(self.filter), self.last_sequence, self.history)


class BallEstimator(LeafSystem):
    """Input ``detection`` (the camera's); outputs ``estimate`` (21): [time of the
    estimate, mean p, v, ω (9), their standard deviations (9), bounced (0/1), detections
    used], and ``covariance`` (81): the mean's covariance (9, 9), row by row. Runs at the
    camera's rate, just after its frames; each new detection is filtered at its capture
    time, and the batch fits it starts are charged from the context's time at which it is
    processed (capture + the camera's latency)."""

    def __init__(self, params: Params, camera: CameraConfig, config: FilterConfig | None = None):
        super().__init__()
        config = config or FilterConfig()
        self.params, self.camera, self.config = params, camera, config
        self._detection = self.DeclareVectorInputPort("detection", 5)
        initial = self._initial_state(BallFilter(params, camera.noise_m, config))
        self._state = self.DeclareAbstractState(AbstractValue.Make(initial))
        offset = min(1e-4, 0.1 * camera.period)
        self.DeclarePeriodicUnrestrictedUpdateEvent(camera.period, offset, self._Update)
        self.DeclareVectorOutputPort(
            "estimate", BasicVector(ESTIMATE_SIZE), self._Output, {self.all_state_ticket()}
        )
        self.DeclareVectorOutputPort(
            "covariance", BasicVector(81), self._Covariance, {self.all_state_ticket()}
        )

    def _initial_state(self, ball_filter: BallFilter) -> _EstimatorState:
        return _EstimatorState(ball_filter)

    def _Update(self, context, state):
        old = context.get_abstract_state(self._state).get_value()
        detection = np.asarray(self._detection.Eval(context))
        if detection[4] <= old.last_sequence:
            return
        new_filter = copy.deepcopy(old.filter)
        # Processed now (the camera delivers each detection after its latency): the batch
        # fits' results become available by this simulated time, not the capture time.
        new_filter.add(float(detection[0]), detection[1:4], processed_at=context.get_time())
        history = old.history
        if new_filter.ready:
            history = history.append((new_filter.time, new_filter.mean.copy(), new_filter.std()))
        new = _EstimatorState(new_filter, float(detection[4]), history)
        state.get_mutable_abstract_state(self._state).set_value(new)

    def _Output(self, context, output):
        output.SetFromVector(context.get_abstract_state(self._state).get_value().filter.vector())

    def _Covariance(self, context, output):
        f = context.get_abstract_state(self._state).get_value().filter
        covariance = f.covariance if f.ready else np.eye(9) * 1e18
        output.SetFromVector(np.asarray(covariance, dtype=float).ravel())

    def history(self, context) -> list:
        return context.get_abstract_state(self._state).get_value().history.to_list()

    def filter(self, context) -> BallFilter:
        """The filter's state in ``context`` (its fits' log: :attr:`BallFilter.fit_log`)."""
        return context.get_abstract_state(self._state).get_value().filter
