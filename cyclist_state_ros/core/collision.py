"""Path prediction, time to collision, collision probability and warning levels with hysteresis.

Both vehicles move over the horizon: the ego at its current speed and yaw rate (a circular arc),
each cyclist by its filter's motion hypotheses (particles, or samples of the Kalman/UKF Gaussian)
plus a manoeuvre spread (random constant acceleration and turn rate per hypothesis) that the
filter's current uncertainty does not contain. A hypothesis collides at the first time its point
lies inside the ego footprint grown by the margin, in the ego's frame at that time. The probability
is the fraction of hypotheses that collide within the horizon; TTC is the mean path's collision time
when the mean path collides, else the median among colliding hypotheses (+inf when none).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property, lru_cache
import math
from typing import NamedTuple

import numpy as np

from cyclist_state_ros.core.ego import EgoVehicle
from cyclist_state_ros.core.tracking import (ConstantVelocityKalman, LeanTurn, MotionSamples,
                                             Track, cos_sin_single, ct_step)
from cyclist_state_ros.core.types import (CollisionWarning, LEVEL_CAUTION, LEVEL_CRITICAL,
                                          LEVEL_NONE, LEVEL_WARNING)


@dataclass(frozen=True)
class CollisionParams:
    """Prediction and warning thresholds (ranges are what the node accepts)."""

    horizon_s: float = 3.0            # prediction horizon, s. 0.5-10.
    path_dt: float = 0.1              # time step of the predicted paths, s. 0.02-1.
    margin_m: float = 0.3             # footprint growth (cyclist's own size, safety), m. 0-3.
    n_samples: int = 200              # motion hypotheses per cyclist. 10-10000.
    maneuver_accel_sigma: float = 0.3   # per-hypothesis constant acceleration std, m/s^2. 0-5.
    maneuver_accel_mean: float = 0.0    # mean of the hypotheses' acceleration, m/s^2. -3-1.
    maneuver_turn_sigma: float = 0.05   # per-hypothesis extra turn rate std, rad/s. 0-1.
    ttc_critical_s: float = 1.2       # CRITICAL: TTC at most this ... 0-10.
    p_critical: float = 0.5           # ... and probability at least this. 0-1.
    ttc_warning_s: float = 2.6        # WARNING. 0-10.
    p_warning: float = 0.55           # 0-1.
    ttc_caution_s: float = 3.0        # CAUTION (<= horizon). 0-10.
    p_caution: float = 0.15           # 0-1.
    min_updates_for_warning: int = 6  # a track needs this many updates to go past CAUTION. 1-50.
    max_velocity_sigma_for_warning: float = 1.0  # ... and a velocity std below this, m/s. 0.1-20.
    raise_frames: int = 2             # frames in a row a higher level must hold to show. 1-20.
    hold_s: float = 0.5               # a shown level lasts at least this long, s. 0-5.
    p_hysteresis: float = 0.1         # a shown level stays while p >= threshold - this. 0-0.5.
    ttc_hysteresis_s: float = 0.3     # ... and TTC <= threshold + this, s. 0-3.
    turn_decay_s: float = 4.0         # time constant of a predicted turn's fading, s. 0.1-100.
    use_observed_acceleration: bool = True  # carry the track's recent speed change forward
    accel_window: int = 5             # recent track speeds the acceleration is fitted to. 4-8.
    accel_significance: float = 3.0   # |a| must exceed this many stds to move the mean. 0-10.
    # A speed change carried last frame stays carried while its slope keeps its sign and this
    # many stds (a braking rider's filtered speed plateaus for a few frames). 0-10.
    accel_hold_significance: float = 1.0
    max_observed_decel: float = 4.0   # clip of the observed deceleration, m/s^2. 0-10.
    max_observed_accel: float = 0.0   # clip of the observed acceleration, m/s^2. 0-10.
    # A filter without a turn state (constant velocity) gets the track's recent heading change.
    use_observed_turn_rate: bool = True
    turn_significance: float = 3.0    # |omega| must exceed this many stds to move the mean. 0-10.
    max_observed_turn_rate: float = 1.0  # clip of the observed turn rate, rad/s. 0-3.
    turn_window: int = 6              # recent track headings the turn rate is fitted to. 4-8.
    min_observed_turn_rate: float = 0.25  # slower heading changes are a weave, not a turn, rad/s.
    # The yaw rate the bicycle's lean shows (seen head-on or from behind) as the observed turn
    # rate, over the last lean_window frames (1-10); it and the heading's must exceed
    # lean_weave_gate (0-10) times the rider's own weave, seen in up to lean_weave_window (4-30)
    # frames before, at least lean_weave_frames (3-30) of them for a lean turn.
    use_lean_turn_rate: bool = True
    lean_window: int = 2
    lean_weave_window: int = 20
    lean_weave_frames: int = 5
    lean_weave_gate: float = 2.0
    # ... and the heading change of its run of leans to one side must exceed lean_swing_gate
    # (0-10) times the largest of the runs the other way before it (a weave's swings alternate,
    # a turn's heading change grows).
    lean_swing_gate: float = 1.0
    # A track that has seen fewer than lean_weave_frames of the rider's weave (born just before
    # a turn: far riders are found late) calls a lean turn when the lean's yaw rate is clear
    # and at least lean_young_min_rate (rad/s, 0-2; 0: never): the weave's frames never come
    # while the turn's run of leans to one side goes on. A constant-velocity track whose lean is
    # seen but has that few weave frames carries its heading's slope only at this rate too.
    lean_young_min_rate: float = 0.4
    # While the lean shows a turn, the paths are also predicted without an observed deceleration
    # and the more alarming prediction kept: the filtered speed's noise reads as braking now
    # and then (the hypotheses keep the acceleration's spread).
    lean_turn_checks_unbraked: bool = True
    # The last lean still counts this long (s, 0-1) after an update that showed none (a
    # detection box's inscribed ellipse has no tilt; a far edge-on wheel often is one).
    lean_max_age_s: float = 0.25
    seed: int = 0                     # random seed of the hypotheses

    def __post_init__(self) -> None:
        if not 0 < self.path_dt <= self.horizon_s:
            raise ValueError(f'need 0 < path_dt <= horizon_s, got {self.path_dt}, {self.horizon_s}')
        for name in ('p_critical', 'p_warning', 'p_caution'):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise ValueError(f'{name} must be in [0, 1], got {getattr(self, name)}')
        if self.n_samples < 1 or self.raise_frames < 1:
            raise ValueError('n_samples and raise_frames must be >= 1')
        if self.lean_window < 1:
            raise ValueError(f'lean_window must be >= 1, got {self.lean_window}')
        if self.lean_weave_frames < 3 or self.lean_swing_gate < 0.0:
            # Fewer than 3 frames measure no weave at all; a negative gate would pass anything.
            raise ValueError(f'need lean_weave_frames >= 3 and lean_swing_gate >= 0, got '
                             f'{self.lean_weave_frames}, {self.lean_swing_gate}')
        if not 0.0 <= self.lean_young_min_rate <= 2.0:
            raise ValueError(f'lean_young_min_rate must be in [0, 2] rad/s, got '
                             f'{self.lean_young_min_rate}')
        if self.lean_weave_frames > self.lean_weave_window:
            # The weave is counted within lean_weave_window: no lean turn could ever be called.
            raise ValueError(f'need lean_weave_frames <= lean_weave_window, got '
                             f'{self.lean_weave_frames}, {self.lean_weave_window}')

    @cached_property
    def times(self) -> np.ndarray:
        n = int(round(self.horizon_s / self.path_dt))
        times = np.arange(n + 1) * self.path_dt
        times.setflags(write=False)  # cached: shared by every call
        return times


def ego_poses(speed: float, yaw_rate: float, times: np.ndarray) -> np.ndarray:
    """(T, 3) ego x, y, yaw at times, in the current base_link (constant speed and yaw rate)."""
    return np.column_stack(ct_step(0.0, speed, yaw_rate, np.asarray(times, dtype=float)))


@lru_cache(maxsize=4)
def _frame_ego_poses(speed: float, yaw_rate: float, params: CollisionParams) -> np.ndarray:
    """ego_poses at params.times, once per frame however many cyclists are assessed."""
    poses = ego_poses(speed, yaw_rate, params.times)
    poses.setflags(write=False)
    return poses


def predict_paths(motion: MotionSamples, times: np.ndarray, accel: np.ndarray | None = None,
                  extra_omega: np.ndarray | None = None, turn_decay_s: float = math.inf
                  ) -> np.ndarray:
    """(n, T, 2) positions of n motion hypotheses at times (ascending, from 0).

    Speed changes by a constant acceleration until it would reverse (a braking cyclist stops);
    the turn rate decays with time constant turn_decay_s (a turn does not last for ever).
    """
    n = len(motion.speed)
    accel = np.zeros(n) if accel is None else accel
    omega = motion.omega + (0.0 if extra_omega is None else extra_omega)
    t = np.asarray(times, dtype=float)[None, :]
    speed0 = motion.speed[:, None]
    a = accel[:, None]
    t_stop = np.where(a < 0, speed0 / np.maximum(-a, 1e-9), np.inf)
    te = np.minimum(t, t_stop)
    distance = speed0 * te + 0.5 * a * te ** 2
    if math.isfinite(turn_decay_s):
        turned = omega[:, None] * turn_decay_s * (1.0 - np.exp(-t / turn_decay_s))
    else:
        turned = omega[:, None] * t
    heading = motion.heading[:, None] + turned
    # Integrate the arc step by step at the mid-step heading (exact enough at 0.1 s steps).
    step = distance[:, 1:] - distance[:, :-1]
    mid = 0.5 * (heading[:, 1:] + heading[:, :-1])
    # x and y as contiguous planes (an interleaved (n, T, 2) array makes every write strided).
    xy = np.empty((2, n, t.shape[1]))
    # Single-precision trig: at most 2e-5 m off after 3 s at 12 m/s.
    for k, trig in enumerate(cos_sin_single(mid)):
        xy[k, :, 0] = 0.0
        np.cumsum(step * trig, axis=1, out=xy[k, :, 1:])
        xy[k] += motion.xy[:, k, None]
    return xy.transpose(1, 2, 0)


def _to_ego_frames(paths: np.ndarray, poses: np.ndarray) -> np.ndarray:
    """(n, T, 2) current-frame points -> each time's ego frame."""
    c, s = np.cos(poses[:, 2]), np.sin(poses[:, 2])
    dx = paths[..., 0] - poses[:, 0]
    dy = paths[..., 1] - poses[:, 1]
    out = np.empty((2,) + dx.shape)  # planes, as predict_paths' (no strided writes)
    out[0] = c * dx + s * dy
    out[1] = -s * dx + c * dy
    return out.transpose(1, 2, 0)


def first_inside(paths: np.ndarray, poses: np.ndarray, times: np.ndarray, ego: EgoVehicle,
                 margin: float) -> np.ndarray:
    """(n,) first time each path is inside the (grown) footprint; +inf when never."""
    inside = ego.contains(_to_ego_frames(paths, poses), margin)
    hit = inside.any(axis=1)
    first = np.argmax(inside, axis=1)
    return np.where(hit, times[first], np.inf)


@dataclass
class Prediction:
    """One cyclist's raw (pre-hysteresis) collision assessment."""

    probability: float
    time_to_collision: float
    distance: float
    path: np.ndarray
    # (probability, TTC) of the other predictions the level is also judged by (a lean turn's
    # unbraked or braked one): the shown level holds while any of them supports it.
    alternatives: tuple[tuple[float, float], ...] = ()
    # Sign of the observed speed change the paths were predicted with (-1 braking, 0 none, +1
    # speeding up); a lean turn's unbraked alternative does not change it.
    speed_change: int = 0


class ObservedTurn(NamedTuple):
    """The turn rate the paths carry beyond the filter's own."""

    omega: float = 0.0       # rad/s
    sigma: float = 0.0       # its std, rad/s
    replaces: bool = False   # it replaces the filter's own turn state
    from_lean: bool = False  # the bicycle's lean shows it (a turn under way)


def observed_turn_rate(track: Track, params: CollisionParams) -> ObservedTurn:
    """The turn rate the paths carry beyond the filter's own (rad/s), its std, whether it
    replaces the filter's turn state, and whether the lean called it.

    The lean's yaw rate (use_lean_turn_rate), where it stands out from the rider's weave (seen
    over at least lean_weave_frames) and its noise, for any filter; a constant-velocity filter
    (no turn state) otherwise gets the recent heading change (use_observed_turn_rate) when it is
    as clear and the lean, where seen, shows it too (and, on a track whose lean has not yet
    measured the weave, at lean_young_min_rate at least). Either fades with turn_decay_s. A turning
    filter's own turn rate is dropped (0, replacing it) by the same rules: when it is within the
    rider's weave or the lean shows less turn.
    """
    lean = (track.lean_turn_rate(params.lean_window, params.lean_weave_window,
                                 params.lean_max_age_s)
            if params.use_lean_turn_rate else LeanTurn())
    gate = params.min_observed_turn_rate
    if math.isfinite(lean.weave):
        gate = max(gate, params.lean_weave_gate * lean.weave)

    def clear(w: float, sigma: float) -> bool:
        # An unclear or slow one (a rider's weave) is ignored: carrying it, or spreading the
        # hypotheses by its noise, would turn a rider beside the car into it.
        return (math.isfinite(sigma) and abs(w) >= params.turn_significance * sigma
                and abs(w) >= gate)

    def clipped(w: float) -> float:
        return float(np.clip(w, -params.max_observed_turn_rate, params.max_observed_turn_rate))

    def lean_shows_less(w: float, sigma: float) -> bool:
        # A turn rate the lean, seen this frame, does not show is over (a swing of the weave)
        # or was never a turn (a new track's velocity settling).
        return (math.copysign(1.0, w) * lean.omega
                < abs(w) - params.turn_significance * math.hypot(lean.sigma, sigma))
    cv = isinstance(track.filter, ConstantVelocityKalman)
    outswings = (params.lean_swing_gate <= 0.0 or math.copysign(1.0, lean.omega) * lean.swing
                 > params.lean_swing_gate * lean.weave_swing)
    if (lean.weave_frames >= params.lean_weave_frames and clear(lean.omega, lean.sigma)
            and outswings):
        # The lean is the yaw rate now; the heading's slope lags a turn's start.
        return ObservedTurn(clipped(lean.omega), lean.sigma, replaces=not cv, from_lean=True)
    if (lean.weave_frames < params.lean_weave_frames and params.lean_young_min_rate > 0.0
            and clear(lean.omega, lean.sigma) and abs(lean.omega) >= params.lean_young_min_rate):
        # Too young a track to know the weave: a lean beyond any weave's yaw rate is a turn.
        return ObservedTurn(clipped(lean.omega), lean.sigma, replaces=not cv, from_lean=True)
    if cv and params.use_observed_turn_rate:
        w_mean, w_sigma = track.turn_rate(params.turn_window)
        # A track whose lean is seen but has not yet measured the weave cannot tell a swing of
        # the heading from a turn any better than its lean: the young lean turn's clear rate.
        young = math.isfinite(lean.sigma) and lean.weave_frames < params.lean_weave_frames
        if (clear(w_mean, w_sigma) and not lean_shows_less(w_mean, w_sigma)
                and not (young and abs(w_mean) < params.lean_young_min_rate)):
            return ObservedTurn(clipped(w_mean), w_sigma)
    if not cv and lean.weave_frames >= params.lean_weave_frames:
        # A turning filter's own turn rate follows a weave's swings: within the weave, or more
        # than the lean shows, it is not a turn (the heading slope's rules above).
        w_own = float(track.filter.mean_motion().omega[0])
        if abs(w_own) < gate or lean_shows_less(w_own, 0.0):
            return ObservedTurn(replaces=True)
    return ObservedTurn()


def assess(track: Track, ego: EgoVehicle, ego_speed: float, ego_yaw_rate: float,
           params: CollisionParams, rng: np.random.Generator,
           speed_change: int = 0) -> Prediction:
    """speed_change: the sign of the speed change this track's paths carried last frame
    (Prediction.speed_change); it stays carried while the slope keeps that sign and
    accel_hold_significance of its stds."""
    times = params.times
    poses = _frame_ego_poses(float(ego_speed), float(ego_yaw_rate), params)
    samples = track.filter.samples(params.n_samples, rng)
    # Observed braking (or speeding up) carries on over the horizon, with its uncertainty.
    a_mean, a_sigma = track.acceleration(params.accel_window)
    if params.use_observed_acceleration and math.isfinite(a_sigma):
        # Only a clear speed change moves the mean; a noisy one only widens the spread.
        held = (speed_change != 0 and math.copysign(1.0, a_mean) == speed_change
                and abs(a_mean) >= params.accel_hold_significance * a_sigma)
        if abs(a_mean) < params.accel_significance * a_sigma and not held:
            a_mean = 0.0
        a_mean = min(max(a_mean, -params.max_observed_decel), params.max_observed_accel)
    else:
        a_mean, a_sigma = 0.0, 0.0
    observed = observed_turn_rate(track, params)
    n = params.n_samples
    # Hypotheses: the observed speed change plus an optional prior lean toward braking (road
    # users tend to yield) and a symmetric manoeuvre spread.
    accel_noise = rng.normal(0.0, math.hypot(params.maneuver_accel_sigma, a_sigma), n + 1)
    mean = track.filter.mean_motion()
    w_mean, w_sigma = observed.omega, observed.sigma
    if observed.replaces:
        # The lean shows the yaw rate now, which a filter's own turn state only follows.
        mean.omega[:] = 0.0
        samples.omega[:] = 0.0
    turn = w_mean + rng.normal(0.0, math.hypot(params.maneuver_turn_sigma, w_sigma), n + 1)
    turn[0] = w_mean
    # Row 0: the mean motion (the reported path); rows 1..n: the hypotheses.
    motion = MotionSamples(*(np.concatenate([getattr(mean, k), getattr(samples, k)])
                             for k in ('xy', 'heading', 'speed', 'omega')))

    def predict(a: float) -> Prediction:
        accel = a + params.maneuver_accel_mean + accel_noise
        accel[0] = a
        paths = predict_paths(motion, times, accel, turn, turn_decay_s=params.turn_decay_s)
        return _prediction(paths, first_inside(paths, poses, times, ego, params.margin_m), ego)
    prediction = predict(a_mean)
    if observed.from_lean and a_mean < 0.0 and params.lean_turn_checks_unbraked:
        # Noise in the filtered speed reads as braking now and then, and a turn's start is
        # where that costs a warning: the turn is also predicted unbraked and the more alarming
        # of the two kept (a rider who does brake in the turn is still warned of).
        unbraked = predict(0.0)
        if _alarm(unbraked, params) > _alarm(prediction, params):
            prediction, unbraked = unbraked, prediction
        prediction.alternatives = ((unbraked.probability, unbraked.time_to_collision),)
    prediction.speed_change = int(np.sign(a_mean))
    return prediction


def _prediction(paths: np.ndarray, ttc_all: np.ndarray, ego: EgoVehicle) -> Prediction:
    """Probability and TTC from the paths' collision times (row 0: the mean path)."""
    mean_path, ttc_samples, ttc_mean = paths[:1], ttc_all[1:], float(ttc_all[0])
    colliding = np.isfinite(ttc_samples)
    hits = ttc_samples[colliding]
    probability = len(hits) / len(ttc_samples)
    if math.isfinite(ttc_mean):
        ttc = ttc_mean
    elif len(hits):
        # The median, as np.median computes it, without its generic machinery.
        hits.sort()  # a copy already (boolean indexing); only sorted where it is needed
        mid = len(hits) // 2
        ttc = float(hits[mid] if len(hits) % 2 else (hits[mid - 1] + hits[mid]) / 2.0)
    else:
        ttc = math.inf
    distance = float(ego.distance(mean_path[0, 0]))
    return Prediction(probability=probability, time_to_collision=ttc, distance=distance,
                      path=np.ascontiguousarray(mean_path[0]))  # not a view of all the paths


def _alarm(prediction: Prediction, params: CollisionParams) -> tuple[int, float, float]:
    """Orders predictions by how alarming they are: level, then probability, then -TTC."""
    return (raw_level(prediction.probability, prediction.time_to_collision, params),
            prediction.probability, -prediction.time_to_collision)


def raw_level(probability: float, ttc: float, params: CollisionParams, p_slack: float = 0.0,
              ttc_slack: float = 0.0) -> int:
    """Level from thresholds; the slacks relax them (used to keep a shown level: hysteresis)."""
    if ttc <= params.ttc_critical_s + ttc_slack and probability >= params.p_critical - p_slack:
        return LEVEL_CRITICAL
    if ttc <= params.ttc_warning_s + ttc_slack and probability >= params.p_warning - p_slack:
        return LEVEL_WARNING
    if ttc <= params.ttc_caution_s + ttc_slack and probability >= params.p_caution - p_slack:
        return LEVEL_CAUTION
    return LEVEL_NONE


@dataclass
class _LevelState:
    shown: int = LEVEL_NONE
    shown_since: float = -math.inf
    support_time: float = -math.inf
    # Frames in a row each level's raw condition has held (index = level; 0 unused).
    runs: list[int] = field(default_factory=lambda: [0] * (LEVEL_CRITICAL + 1))


class WarningHysteresis:
    """Per-cyclist shown levels: raised after raise_frames frames, lowered after hold_s unsupported.

    A higher level is shown once its raw condition held raise_frames frames in a row (each level
    counts its own run: a CAUTION frame before them does not delay a WARNING). A shown level is
    kept while the relaxed condition (thresholds loosened by p_hysteresis and ttc_hysteresis_s)
    supports it, and for hold_s after that.
    """

    def __init__(self, params: CollisionParams) -> None:
        self.params = params
        self.states: dict[str, _LevelState] = {}

    def update(self, cyclist_id: str, time: float, probability: float, ttc: float,
               max_level: int = LEVEL_CRITICAL,
               alternatives: tuple[tuple[float, float], ...] = ()) -> int:
        """The level to show; max_level caps the raw level (a track too young to warn). Each
        level is judged by the most alarming of (probability, ttc) and the alternatives."""
        p = self.params
        st = self.states.setdefault(cyclist_id, _LevelState())
        judged = ((probability, ttc), *alternatives)
        raw = min(max(raw_level(q, t, p) for q, t in judged), max_level)
        for level in range(LEVEL_CAUTION, LEVEL_CRITICAL + 1):
            st.runs[level] = st.runs[level] + 1 if raw >= level else 0
        if raw > st.shown:
            held = [level for level in range(st.shown + 1, raw + 1)
                    if st.runs[level] >= p.raise_frames]
            if held:
                st.shown, st.shown_since, st.support_time = max(held), time, time
        relaxed = max(raw_level(q, t, p, p.p_hysteresis, p.ttc_hysteresis_s) for q, t in judged)
        if relaxed >= st.shown:
            st.support_time = time
        elif time - max(st.support_time, st.shown_since) >= p.hold_s:
            st.shown = max(relaxed, raw)
            st.shown_since = st.support_time = time
        return st.shown

    def forget_except(self, alive: set[str]) -> None:
        for key in [k for k in self.states if k not in alive]:
            del self.states[key]


class CollisionPredictor:
    """Warnings for the tracker's confirmed tracks, with per-cyclist hysteresis."""

    def __init__(self, ego: EgoVehicle = EgoVehicle(),
                 params: CollisionParams = CollisionParams()) -> None:
        self.ego = ego
        self.params = params
        self.rng = np.random.default_rng(params.seed)
        self.hysteresis = WarningHysteresis(params)
        self.speed_changes: dict[str, int] = {}

    def reset(self) -> None:
        self.hysteresis = WarningHysteresis(self.params)
        self.speed_changes = {}

    def warnings(self, time: float, tracks: list[Track], ego_speed: float,
                 ego_yaw_rate: float) -> list[CollisionWarning]:
        out = []
        for track in tracks:
            pred = assess(track, self.ego, ego_speed, ego_yaw_rate, self.params, self.rng,
                          self.speed_changes.get(track.id, 0))
            self.speed_changes[track.id] = pred.speed_change
            # A new track's velocity is still mostly its prior (a standing start), and a very
            # uncertain velocity makes any probability a guess: such a track may show CAUTION
            # but not WARNING.
            _, cov = track.filter.mean_cov()
            velocity_sigma = math.sqrt(max(float(np.linalg.eigvalsh(cov[2:, 2:])[-1]), 0.0))
            unsure = (track.updates < self.params.min_updates_for_warning
                      or velocity_sigma > self.params.max_velocity_sigma_for_warning)
            cap = LEVEL_CAUTION if unsure else LEVEL_CRITICAL
            level = self.hysteresis.update(track.id, time, pred.probability,
                                           pred.time_to_collision, cap, pred.alternatives)
            out.append(CollisionWarning(cyclist_id=track.id, level=level,
                                        probability=pred.probability,
                                        time_to_collision=pred.time_to_collision,
                                        distance=pred.distance, predicted_path=pred.path,
                                        path_dt=self.params.path_dt))
        alive = {t.id for t in tracks}
        self.hysteresis.forget_except(alive)
        self.speed_changes = {k: v for k, v in self.speed_changes.items() if k in alive}
        return out
