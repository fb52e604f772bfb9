"""Scoring the cyclist-state and collision stage on sequences with ground truth.

A sequence is a list of frames, each with the predictor's input (wheel ellipses with front/rear
labels, ego speed and yaw rate) and the true cyclists in that frame's base_link, plus the ego's
world pose (to carry future true positions into an earlier frame's base_link) and every cyclist's
true collision time (None: never). run_sequence() drives the tracker and the collision predictor
over it; summarize() turns many runs into recall, lead times, false alarms and state errors.
"""
from __future__ import annotations

from dataclasses import dataclass, field
import math
import time as _time
from typing import Callable

import numpy as np
from scipy.optimize import linear_sum_assignment

from cyclist_state_ros.core.camera import CameraModel
from cyclist_state_ros.core.collision import CollisionParams, CollisionPredictor
from cyclist_state_ros.core.ego import EgoVehicle
from cyclist_state_ros.core.tracking import CyclistTracker, FrameInput, StepResult, TrackerParams
from cyclist_state_ros.core.types import LEVEL_WARNING, CollisionWarning, CyclistState
from cyclist_state_ros.core.wheel_geometry import wrap_angle

HORIZONS_S = (0.0, 1.0, 2.0)
# Position errors are also reported for cyclists this close (monocular range error grows with the
# square of the distance) and for tracks at least this old (a new track's velocity is its prior).
NEAR_RANGE_M = 20.0
SETTLED_AGE_S = 1.0
# Range buckets (m, from base_link) of the 1 s position error, reported beside the overall one.
RANGE_BUCKETS_M = (0.0, 10.0, 20.0, 40.0, math.inf)
# Bins of the predicted collision probability for its calibration table (the last one holds 1).
PROBABILITY_BINS = tuple(k / 10 for k in range(11))
# 95 % points of chi-square with 4 and 2 degrees of freedom: a consistent filter's (x, y, vx, vy)
# error, or its position's or velocity's, falls inside its covariance's ellipsoid of this size
# 95 % of the time.
CHI2_95 = {4: 9.4877, 2: 5.9915}


@dataclass
class TrueCyclist:
    trackid: str
    x: float
    y: float
    heading: float
    speed: float


@dataclass
class EvalFrame:
    time: float
    frame: FrameInput
    ego_speed: float
    ego_yaw_rate: float
    ego_pose: tuple[float, float, float]  # world x, y, yaw of base_link
    cyclists: list[TrueCyclist]


@dataclass
class EvalSequence:
    name: str
    scenario: str
    camera: CameraModel
    ego: EgoVehicle
    frames: list[EvalFrame]
    collision_times: dict[str, float | None]  # trackid -> first footprint entry (s) or None
    roles: dict[str, str] = field(default_factory=dict)  # trackid -> scenario role, when known

    @property
    def collides(self) -> bool:
        return any(t is not None for t in self.collision_times.values())


@dataclass
class SequenceResult:
    name: str
    scenario: str
    collides: bool
    # trackid -> lead time (s) of the first WARNING+ before the collision, None when never warned.
    lead_times: dict[str, float | None] = field(default_factory=dict)
    roles: dict[str, str] = field(default_factory=dict)
    # Any WARNING+ while no cyclist of the sequence collides (the sequence-level false alarm).
    false_alarm: bool = False
    # Non-colliding true cyclists whose matched track reached WARNING+.
    cyclist_false_alarms: int = 0
    clear_cyclists: int = 0
    position_errors: dict[float, list[float]] = field(default_factory=dict)
    # The true cyclist's distance from base_link's origin, and the track's age (s since its first
    # confirmed state), for each entry of position_errors.
    position_ranges: dict[float, list[float]] = field(default_factory=dict)
    position_ages: dict[float, list[float]] = field(default_factory=dict)
    heading_errors_deg: list[float] = field(default_factory=list)
    speed_errors: list[float] = field(default_factory=list)
    update_ms: list[float] = field(default_factory=list)  # per frame, per cyclist
    # Per matched track and frame before contact: the predicted collision probability and
    # whether the true cyclist did enter the footprint within the prediction horizon.
    probability_outcomes: list[tuple[float, bool]] = field(default_factory=list)
    # Per matched track and frame before contact: the state's error against the truth
    # squared in its own covariance's metric (the NEES), of (x, y, vx, vy), (x, y), (vx, vy).
    state_nees: list[tuple[float, float, float]] = field(default_factory=list)
    max_level: int = 0
    notes: list[str] = field(default_factory=list)


def _to_base(points_world: np.ndarray, pose: tuple[float, float, float]) -> np.ndarray:
    x, y, yaw = pose
    c, s = math.cos(yaw), math.sin(yaw)
    d = np.asarray(points_world, dtype=float) - (x, y)
    return np.stack([c * d[..., 0] + s * d[..., 1], -s * d[..., 0] + c * d[..., 1]], axis=-1)


def _to_world(points_base: np.ndarray, pose: tuple[float, float, float]) -> np.ndarray:
    x, y, yaw = pose
    c, s = math.cos(yaw), math.sin(yaw)
    p = np.asarray(points_base, dtype=float)
    return np.stack([x + c * p[..., 0] - s * p[..., 1], y + s * p[..., 0] + c * p[..., 1]], axis=-1)


def _match(states_xy: np.ndarray, truth_xy: np.ndarray, gate: float) -> list[tuple[int, int]]:
    if len(states_xy) == 0 or len(truth_xy) == 0:
        return []
    d = np.linalg.norm(states_xy[:, None, :] - truth_xy[None, :, :], axis=2)
    rows, cols = linear_sum_assignment(np.where(d > gate, 1e6, d))
    return [(int(r), int(c)) for r, c in zip(rows, cols) if d[r, c] <= gate]


def run_sequence(seq: EvalSequence, tracker_params: TrackerParams,
                 collision_params: CollisionParams, match_gate: float = 2.0,
                 should_stop: Callable[[], bool] | None = None,
                 on_frame: Callable[[EvalFrame, StepResult, list[CollisionWarning]], None]
                 | None = None) -> SequenceResult:
    """Tracker and collision predictor over the sequence, scored against its truth. on_frame
    sees each frame with what the tracker and the predictor made of it (the evaluation's
    videos); it is not timed."""
    tracker = CyclistTracker(tracker_params)
    predictor = CollisionPredictor(seq.ego, collision_params)
    result = SequenceResult(name=seq.name, scenario=seq.scenario, collides=seq.collides,
                            roles=dict(seq.roles),
                            position_errors={h: [] for h in HORIZONS_S},
                            position_ranges={h: [] for h in HORIZONS_S},
                            position_ages={h: [] for h in HORIZONS_S})
    collisions = seq.collision_times
    first_warning: dict[str, float] = {}
    first_seen: dict[str, float] = {}
    warned_clear: set[str] = set()
    # World positions of the true cyclists per frame time, for the horizon errors.
    truth_world = [{c.trackid: _to_world(np.array([c.x, c.y]), f.ego_pose) for c in f.cyclists}
                   for f in seq.frames]
    times = np.array([f.time for f in seq.frames])
    frame_dt = float(np.median(np.diff(times))) if len(times) > 1 else 0.1
    for k, f in enumerate(seq.frames):
        if should_stop is not None and should_stop():
            break
        t0 = _time.perf_counter()
        step = tracker.step(f.time, f.frame, seq.camera, f.ego_speed, f.ego_yaw_rate)
        warnings = predictor.warnings(f.time, step.tracks, f.ego_speed, f.ego_yaw_rate)
        elapsed_ms = (_time.perf_counter() - t0) * 1e3
        if on_frame is not None:
            on_frame(f, step, warnings)
        n_cyclists = max(len(tracker.tracks), 1)
        result.update_ms.append(elapsed_ms / n_cyclists)
        result.notes.extend(step.notes)
        level_by_id = {w.cyclist_id: w for w in warnings}
        if warnings:
            result.max_level = max(result.max_level, max(w.level for w in warnings))
        if not seq.collides and any(w.level >= LEVEL_WARNING for w in warnings):
            result.false_alarm = True
        states_xy = np.array([[s.x, s.y] for s in step.states]).reshape(-1, 2)
        truth_xy = np.array([[c.x, c.y] for c in f.cyclists]).reshape(-1, 2)
        for s in step.states:
            first_seen.setdefault(s.id, f.time)
        for si, ti in _match(states_xy, truth_xy, match_gate):
            s, c = step.states[si], f.cyclists[ti]
            w = level_by_id.get(s.id)
            t_col = collisions.get(c.trackid)
            if w is not None and w.level >= LEVEL_WARNING:
                if t_col is not None and f.time <= t_col and c.trackid not in first_warning:
                    first_warning[c.trackid] = f.time
                if t_col is None:
                    warned_clear.add(c.trackid)
            if t_col is not None and f.time > t_col:
                continue  # after contact the state is no longer the point
            if w is not None:
                result.probability_outcomes.append(
                    (w.probability, t_col is not None
                     and t_col - f.time <= collision_params.horizon_s))
            nees = _nees(s, c)
            if nees is not None:
                result.state_nees.append(nees)
            result.heading_errors_deg.append(abs(math.degrees(float(wrap_angle(s.heading
                                                                               - c.heading)))))
            result.speed_errors.append(abs(s.speed - c.speed))
            for h in HORIZONS_S:
                j = int(np.argmin(np.abs(times - (f.time + h))))
                if abs(times[j] - (f.time + h)) > 0.5 * frame_dt:
                    continue  # no frame at that horizon (sequence ends)
                future = truth_world[j].get(c.trackid)
                if future is None:
                    continue
                true_xy = _to_base(future, f.ego_pose)
                if w is not None and len(w.predicted_path):
                    idx = int(round(h / w.path_dt))
                    if idx >= len(w.predicted_path):
                        continue
                    pred = w.predicted_path[idx]
                else:
                    pred = np.array([s.x + s.vx * h, s.y + s.vy * h])
                result.position_errors[h].append(float(np.linalg.norm(pred - true_xy)))
                result.position_ranges[h].append(math.hypot(c.x, c.y))
                result.position_ages[h].append(f.time - first_seen[s.id])
    for trackid, t_col in collisions.items():
        if t_col is None:
            result.clear_cyclists += 1
            continue
        t_warn = first_warning.get(trackid)
        result.lead_times[trackid] = None if t_warn is None else t_col - t_warn
    result.cyclist_false_alarms = len(warned_clear)
    return result


def _nees(state: CyclistState, truth: TrueCyclist) -> tuple[float, float, float] | None:
    """The state's error squared in its covariance's metric: of (x, y, vx, vy), of the
    position and of the velocity; None when that covariance is singular or not finite."""
    error = np.array([state.x - truth.x, state.y - truth.y,
                      state.vx - truth.speed * math.cos(truth.heading),
                      state.vy - truth.speed * math.sin(truth.heading)])
    cov = np.asarray(state.covariance, dtype=float)
    if cov.shape != (4, 4) or not np.all(np.isfinite(cov)):
        return None
    try:
        values = tuple(float(e @ np.linalg.solve(c, e)) for e, c in (
            (error, cov), (error[:2], cov[:2, :2]), (error[2:], cov[2:, 2:])))
    except np.linalg.LinAlgError:
        return None
    return values if all(math.isfinite(v) and v >= 0.0 for v in values) else None


def nees_summary(values: list[tuple[float, float, float]]) -> dict:
    """Mean, median and share within the 95 % ellipsoid of each NEES. A consistent filter's
    state (4 dof): 4, 3.36, 0.95; position or velocity (2 dof): 2, 1.39, 0.95. Less: its
    covariance is wider than its errors are; more: narrower."""
    out: dict = {'samples': len(values)}
    a = np.array(values, dtype=float).reshape(-1, 3)
    for k, (name, dof) in enumerate((('state', 4), ('position', 2), ('velocity', 2))):
        v = a[:, k]
        out[name] = {'mean': float(v.mean()) if len(v) else None,
                     'median': float(np.median(v)) if len(v) else None,
                     'within_95': float(np.mean(v <= CHI2_95[dof])) if len(v) else None}
    return out


def probability_calibration(outcomes: list[tuple[float, bool]]) -> dict:
    """Brier score and a reliability table of predicted collision probabilities against what
    happened: per bin the count, the mean predicted probability and the observed rate."""
    if not outcomes:
        return {'samples': 0, 'brier_score': None, 'bins': []}
    p = np.array([q for q, _ in outcomes], dtype=float)
    hit = np.array([o for _, o in outcomes], dtype=float)
    edges = np.array(PROBABILITY_BINS)
    index = np.clip(np.searchsorted(edges, p, side='right') - 1, 0, len(edges) - 2)
    bins = []
    for k in range(len(edges) - 1):
        inside = index == k
        n = int(inside.sum())
        bins.append({'p_low': float(edges[k]), 'p_high': float(edges[k + 1]), 'samples': n,
                     'mean_probability': float(p[inside].mean()) if n else None,
                     'observed_rate': float(hit[inside].mean()) if n else None})
    return {'samples': len(p), 'brier_score': float(np.mean((p - hit) ** 2)), 'bins': bins}


def _median(values: list[float]) -> float | None:
    return float(np.median(values)) if values else None


def summarize(results: list[SequenceResult], min_lead_s: float = 1.0) -> dict:
    """JSON-ready summary; the keys are the interface of `cyclist-state evaluate collision`."""
    leads = [lt for r in results for lt in r.lead_times.values()]
    warned = [lt for lt in leads if lt is not None]
    clear_sequences = [r for r in results if not r.collides]
    clear_cyclists = sum(r.clear_cyclists for r in results)
    out = {
        'sequences': len(results),
        'collision_cyclists': len(leads),
        'recall': (len(warned) / len(leads)) if leads else None,
        f'recall_at_{min_lead_s:g}s_lead': (sum(lt >= min_lead_s for lt in warned) / len(leads))
        if leads else None,
        'recall_at_1.5s_lead': (sum(lt >= 1.5 for lt in warned) / len(leads)) if leads else None,
        'lead_time_median_s': _median(warned),
        'lead_time_min_s': float(min(warned)) if warned else None,
        'no_collision_sequences': len(clear_sequences),
        'false_alarm_rate': (sum(r.false_alarm for r in clear_sequences) / len(clear_sequences))
        if clear_sequences else None,
        'clear_cyclists': clear_cyclists,
        'cyclist_false_alarm_rate': (sum(r.cyclist_false_alarms for r in results) / clear_cyclists)
        if clear_cyclists else None,
    }
    for h in HORIZONS_S:
        errs = [e for r in results for e in r.position_errors.get(h, [])]
        out[f'position_error_{h:g}s_median_m'] = _median(errs)
        out[f'position_error_{h:g}s_p90_m'] = float(np.percentile(errs, 90)) if errs else None
        near = [e for r in results for e, d in zip(r.position_errors.get(h, []),
                                                   r.position_ranges.get(h, []))
                if d <= NEAR_RANGE_M]
        out[f'position_error_{h:g}s_median_m_within_{NEAR_RANGE_M:g}m'] = _median(near)
        settled = [e for r in results for e, a in zip(r.position_errors.get(h, []),
                                                      r.position_ages.get(h, []))
                   if a >= SETTLED_AGE_S]
        out[f'position_error_{h:g}s_median_m_track_age_{SETTLED_AGE_S:g}s'] = _median(settled)
    buckets = {}
    errs = [(e, d, a) for r in results
            for e, d, a in zip(r.position_errors.get(1.0, []), r.position_ranges.get(1.0, []),
                               r.position_ages.get(1.0, []))]
    for lo, hi in zip(RANGE_BUCKETS_M[:-1], RANGE_BUCKETS_M[1:]):
        inside = [(e, a) for e, d, a in errs if lo <= d < hi]
        settled = [e for e, a in inside if a >= SETTLED_AGE_S]
        # Split by track age: is a bucket's error the range's or that of newborn tracks?
        buckets[f'{lo:g}-{hi:g}m'] = {
            'samples': len(inside), 'median_m': _median([e for e, _ in inside]),
            f'samples_track_age_{SETTLED_AGE_S:g}s': len(settled),
            f'median_m_track_age_{SETTLED_AGE_S:g}s': _median(settled)}
    out['position_error_1s_by_range'] = buckets
    heading = [e for r in results for e in r.heading_errors_deg]
    speed = [e for r in results for e in r.speed_errors]
    ms = [m for r in results for m in r.update_ms]
    out.update({
        'heading_error_median_deg': _median(heading),
        'speed_error_median_mps': _median(speed),
        'ms_per_update': float(np.mean(ms)) if ms else None,
        'ms_per_update_p95': float(np.percentile(ms, 95)) if ms else None,
        'collision_probability_calibration': probability_calibration(
            [o for r in results for o in r.probability_outcomes]),
        'state_nees': nees_summary([v for r in results for v in r.state_nees]),
        'missed': sorted(f'{r.name}:{tid}' for r in results for tid, lt in r.lead_times.items()
                         if lt is None or lt < min_lead_s),
        'false_alarms': sorted(r.name for r in clear_sequences if r.false_alarm),
    })
    per_scenario: dict[str, dict] = {}
    for r in results:
        s = per_scenario.setdefault(r.scenario, {'sequences': 0, 'warned': 0, 'collisions': 0,
                                                 'false_alarms': 0, 'lead_times_s': []})
        s['sequences'] += 1
        s['false_alarms'] += int(r.false_alarm)
        for lt in r.lead_times.values():
            s['collisions'] += 1
            if lt is not None:
                s['warned'] += 1
                s['lead_times_s'].append(round(lt, 2))
    out['per_scenario'] = per_scenario
    # Colliding cyclists by the role they were drawn with (a multi scene mixes roles).
    per_role: dict[str, dict] = {}
    for r in results:
        for tid, lt in r.lead_times.items():
            # One counter per distinct lead (min_lead_s may itself be 1.5 s).
            leads = {f'warned_{lead:g}s': lead for lead in (min_lead_s, 1.5)}
            s = per_role.setdefault(r.roles.get(tid, r.scenario),
                                    {'collisions': 0, 'warned': 0, **dict.fromkeys(leads, 0),
                                     'lead_times_s': []})
            s['collisions'] += 1
            if lt is not None:
                s['warned'] += 1
                for key, lead in leads.items():
                    s[key] += int(lt >= lead)
                s['lead_times_s'].append(round(lt, 2))
    for s in per_role.values():
        s['lead_time_median_s'] = _median(s['lead_times_s'])
        s['lead_time_min_s'] = min(s['lead_times_s']) if s['lead_times_s'] else None
    out['per_collision_role'] = per_role
    return out
