"""Wheels -> cyclists within a frame, and cyclist measurements -> tracks across frames.

Pairing: wheels the detector grouped (cyclist_index) stay together; the rest pair geometrically by
a plausible wheelbase on the ground (with the ground points' uncertainty), similar image size and
compatible front/rear labels. Association: Mahalanobis gating and the Hungarian assignment
(scipy.optimize.linear_sum_assignment). Track life: tentative -> confirmed after M hits in the last
N frames, deleted after too many misses or too long coasting.
"""
from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field
import math

import numpy as np
from scipy.optimize import linear_sum_assignment

from cyclist_state_ros.core.types import WHEEL_FRONT, WHEEL_REAR, WHEEL_UNKNOWN
from cyclist_state_ros.core.wheel_geometry import WheelsOnGround, wrap_angle


@dataclass(frozen=True)
class PairingParams:
    """Front/rear pairing within one frame."""

    # Plausible wheelbase on the ground (contact point to contact point), m. 0.5-2.0.
    wheelbase_min: float = 0.85
    wheelbase_max: float = 1.25
    # Gate in standard deviations of the measured wheel distance beyond [min, max]. 1-10.
    wheelbase_gate_sigma: float = 3.0
    # Largest |log| ratio of the two wheels' image semi-major axes. 0.05-2.
    max_log_size_ratio: float = 0.4
    # Ground-point variance added for a single wheel: the cyclist's centre lies half a
    # wheelbase away along an unknown direction, m^2. 0-1.
    single_wheel_extra_var: float = 0.3
    # A pair vector whose along-std exceeds this fraction of its length may be flipped: its
    # heading then counts modulo pi (motion resolves it). 0.05-2.
    flip_sigma_fraction: float = 0.35

    def __post_init__(self) -> None:
        if not 0 < self.wheelbase_min <= self.wheelbase_max:
            raise ValueError(f'need 0 < wheelbase_min <= wheelbase_max, got '
                             f'{self.wheelbase_min}..{self.wheelbase_max}')

    @property
    def wheelbase_mean(self) -> float:
        return 0.5 * (self.wheelbase_min + self.wheelbase_max)


@dataclass
class CyclistMeasurement:
    """One cyclist seen in one frame (base_link of that frame).

    xy, cov: midpoint of the wheel contacts (or the single wheel) and its covariance.
    heading: fused heading from the rear->front vector and the axis ratios (NaN without one);
    heading_mod_pi: True when front and rear are unknown, so heading is only known modulo pi.
    wheel_bearing, wheel_ratio, wheel_ratio_sigma, wheel_cos_elevation: per-wheel axis-ratio cues
    (the particle filter weighs them directly). candidates: headings compatible with the axis ratio
    of the first wheel (four-fold), used to resolve the heading by motion when no pair vector.
    wheel_indices: indices into the frame's ellipse list. For a single wheel, xy is the wheel's own
    ground point with cov grown by the unknown half-wheelbase offset; single_wheel_cov is the
    wheel's covariance alone and single_wheel_label its WHEEL_* label, so a filter that knows the
    heading can place the cyclist's centre half a wheelbase behind (front) or ahead (rear).
    """

    xy: np.ndarray
    cov: np.ndarray
    heading: float
    heading_sigma: float
    heading_mod_pi: bool
    candidates: np.ndarray
    candidate_sigma: float
    wheel_bearing: np.ndarray
    wheel_ratio: np.ndarray
    wheel_ratio_sigma: np.ndarray
    wheel_cos_elevation: np.ndarray
    wheel_indices: tuple[int, ...]
    single_wheel_label: int = WHEEL_UNKNOWN
    single_wheel_cov: np.ndarray | None = None
    # Per wheel |heading - bearing| folded into [0, pi/2] from the axis ratio, and its std: the
    # heading to within the four-fold ambiguity that a track's own heading resolves.
    wheel_delta: np.ndarray = field(default_factory=lambda: np.zeros(0))
    wheel_delta_sigma: np.ndarray = field(default_factory=lambda: np.zeros(0))
    # The rear->front vector's own heading and std (before the axis ratios are fused into
    # heading; modulo pi as heading is); NaN, inf for a single wheel.
    vector_heading: float = math.nan
    vector_sigma: float = math.inf
    # Per wheel the major axis' tilt, its std and the basis that turns it into the bicycle's lean
    # for a given heading (wheel_geometry.lean_from_tilt).
    wheel_tilt: np.ndarray = field(default_factory=lambda: np.zeros(0))
    wheel_tilt_sigma: np.ndarray = field(default_factory=lambda: np.zeros(0))
    wheel_lean_basis: np.ndarray = field(default_factory=lambda: np.zeros((0, 3, 2)))
    # Chance that xy is an outlier (a wrong fit or pairing): the tracker's
    # filter.particle_outlier_prob for positions from fitted ellipses, 0 for exact outlines.
    outlier_prob: float = 0.0

    @property
    def n_wheels(self) -> int:
        return len(self.wheel_indices)


def circular_mean(angles: list[float], sigmas: list[float]) -> tuple[float, float]:
    """Inverse-variance weighted mean of angles that are already close to one another."""
    # Plain floats: one to three angles, where numpy's per-call overhead is the time. (Sums in
    # order, as numpy's of so few elements.)
    w = [1.0 / max(float(s), 1e-3) ** 2 for s in sigmas]
    ref = float(angles[w.index(max(w))])
    total = sum(w)
    mean = ref + sum(wi * wrap_angle(float(a) - ref) for wi, a in zip(w, angles)) / total
    return wrap_angle(mean), 1.0 / math.sqrt(total)


def _measurement(wheels: WheelsOnGround, idx: list[int], labels: np.ndarray,
                 params: PairingParams) -> CyclistMeasurement:
    common = dict(wheel_bearing=wheels.bearing[idx].copy(),
                  wheel_ratio=wheels.axis_ratio[idx].copy(),
                  wheel_ratio_sigma=wheels.ratio_sigma[idx].copy(),
                  wheel_cos_elevation=wheels.cos_elevation[idx].copy(),
                  wheel_delta=wheels.delta[idx].copy(),
                  wheel_delta_sigma=wheels.delta_sigma[idx].copy(),
                  wheel_tilt=wheels.tilt[idx].copy(),
                  wheel_tilt_sigma=wheels.tilt_sigma[idx].copy(),
                  wheel_lean_basis=wheels.lean_basis[idx].copy(),
                  candidates=wheels.heading_candidates(idx[0]),
                  candidate_sigma=float(wheels.delta_sigma[idx[0]]), wheel_indices=tuple(idx))
    if len(idx) == 1:
        i = idx[0]
        cov = wheels.cov[i] + params.single_wheel_extra_var * np.eye(2)
        return CyclistMeasurement(xy=wheels.xy[i].copy(), cov=cov, heading=math.nan,
                                  heading_sigma=math.inf, heading_mod_pi=True,
                                  single_wheel_label=int(labels[i]),
                                  single_wheel_cov=wheels.cov[i].copy(), **common)
    i, j = idx
    # Orient rear -> front when the labels say which is which.
    mod_pi = True
    if labels[i] == WHEEL_REAR or labels[j] == WHEEL_FRONT:
        mod_pi = False
    elif labels[i] == WHEEL_FRONT or labels[j] == WHEEL_REAR:
        i, j = j, i
        mod_pi = False
    vec = wheels.xy[j] - wheels.xy[i]
    length = float(np.linalg.norm(vec))
    vec_cov = wheels.cov[i] + wheels.cov[j]
    perp = np.array([-vec[1], vec[0]]) / max(length, 1e-6)
    vec_heading = math.atan2(vec[1], vec[0])
    vec_sigma = min(math.sqrt(float(perp @ vec_cov @ perp)) / max(length, 1e-6), math.pi)
    # Along the line of sight far away, range noise can exceed the wheelbase and flip the vector:
    # its orientation is then not measured, only its axis.
    along = vec / max(length, 1e-6)
    if math.sqrt(float(along @ vec_cov @ along)) > params.flip_sigma_fraction * length:
        mod_pi = True
    angles, sigmas = [vec_heading], [vec_sigma]
    for w in (i, j):
        cands = wheels.heading_candidates(w)
        diff = wrap_angle(cands - vec_heading)
        if mod_pi:
            diff = wrap_angle(2.0 * diff) / 2.0
        order = np.argsort(np.abs(diff))
        gate = 2.5 * math.hypot(vec_sigma, float(wheels.delta_sigma[w]))
        # Fuse the axis-ratio heading only when the pair vector picks one candidate clearly;
        # otherwise a wrong pick would come out with the axis ratio's small std.
        if abs(diff[order[0]]) > gate or abs(diff[order[1]]) < gate:
            continue
        angle = float(vec_heading + diff[order[0]])
        angles.append(angle)
        sigmas.append(float(wheels.delta_sigma[w]))
    heading, heading_sigma = circular_mean(angles, sigmas)
    return CyclistMeasurement(xy=0.5 * (wheels.xy[i] + wheels.xy[j]),
                              cov=0.25 * (wheels.cov[i] + wheels.cov[j]), heading=heading,
                              heading_sigma=heading_sigma, heading_mod_pi=mod_pi,
                              vector_heading=vec_heading, vector_sigma=vec_sigma, **common)


def pair_wheels(wheels: WheelsOnGround, labels: np.ndarray | None = None,
                groups: np.ndarray | None = None,
                params: PairingParams = PairingParams()) -> list[CyclistMeasurement]:
    """Group the valid wheels of one frame into cyclists (pairs, or single wheels left over).

    labels: WHEEL_* per wheel (WHEEL_UNKNOWN when not known); groups: the detector's cyclist_index
    per wheel (-1 unknown). Wheels sharing a group index are one cyclist; a group of more than two
    keeps its best-fitting pair and releases the rest to geometric pairing.
    """
    n = len(wheels)
    labels = np.full(n, WHEEL_UNKNOWN) if labels is None else np.asarray(labels)
    groups = np.full(n, -1) if groups is None else np.asarray(groups)
    if len(labels) != n or len(groups) != n:
        raise ValueError(f'labels ({len(labels)}) and groups ({len(groups)}) must match the '
                         f'{n} wheels')
    valid = [i for i in range(n) if wheels.valid[i]]
    used: set[int] = set()
    out: list[CyclistMeasurement] = []

    def pair_cost(i: int, j: int) -> float:
        if labels[i] != WHEEL_UNKNOWN and labels[i] == labels[j]:
            return math.inf
        size_ratio = wheels.semi_major_px[i] / wheels.semi_major_px[j]
        if abs(math.log(size_ratio)) > params.max_log_size_ratio:
            return math.inf
        vec = wheels.xy[j] - wheels.xy[i]
        dist = float(np.linalg.norm(vec))
        u = vec / max(dist, 1e-6)
        sigma = math.sqrt(float(u @ (wheels.cov[i] + wheels.cov[j]) @ u))
        excess = max(params.wheelbase_min - dist, dist - params.wheelbase_max, 0.0)
        if excess > params.wheelbase_gate_sigma * sigma:
            return math.inf
        # Outside the plausible range: the squared excess in std; inside, a weak pull to the
        # mean wheelbase only breaks ties between otherwise equal pairings.
        tie_break = 1e-2 * ((dist - params.wheelbase_mean) / max(sigma, 0.1)) ** 2
        return (excess / sigma) ** 2 + tie_break

    for g in sorted(set(int(groups[i]) for i in valid) - {-1}):
        members = [i for i in valid if groups[i] == g]
        if len(members) == 1:
            continue  # a lone grouped wheel may still pair geometrically below
        best = min(((pair_cost(i, j), i, j)
                    for a, i in enumerate(members) for j in members[a + 1:]),
                   default=(math.inf, -1, -1))
        if len(members) == 2 and not math.isfinite(best[0]):
            # The detector says these belong together; trust it unless the labels clash.
            i, j = members
            if not (labels[i] != WHEEL_UNKNOWN and labels[i] == labels[j]):
                best = (0.0, i, j)
        if math.isfinite(best[0]):
            out.append(_measurement(wheels, [best[1], best[2]], labels, params))
            used.update((best[1], best[2]))

    free = [i for i in valid if i not in used]
    candidates = sorted((pair_cost(i, j), i, j) for a, i in enumerate(free) for j in free[a + 1:])
    for cost, i, j in candidates:
        if not math.isfinite(cost):
            break
        if i in used or j in used:
            continue
        out.append(_measurement(wheels, [i, j], labels, params))
        used.update((i, j))
    for i in free:
        if i not in used:
            out.append(_measurement(wheels, [i], labels, params))
    return out


def associate(cost: np.ndarray, gate: float) -> tuple[list[tuple[int, int]], list[int], list[int]]:
    """Hungarian assignment of tracks (rows) to measurements (columns) with costs above gate barred.

    Returns (matches, unmatched rows, unmatched columns).
    """
    n_rows, n_cols = cost.shape
    if n_rows == 0 or n_cols == 0:
        return [], list(range(n_rows)), list(range(n_cols))
    barred = ~np.isfinite(cost) | (cost > gate)
    if n_rows == 1 or n_cols == 1:
        # One track or one measurement (most frames): the cheapest allowed cell is the optimum.
        flat = np.where(barred, np.inf, cost).ravel()
        best = int(np.argmin(flat))
        matches = [] if not math.isfinite(flat[best]) else (
            [(0, best)] if n_rows == 1 else [(best, 0)])
    else:
        # A finite stand-in larger than any allowed total keeps the solver away from barred cells.
        big = (np.nansum(np.where(barred, 0.0, np.abs(cost))) + 1.0) * 10.0
        rows, cols = linear_sum_assignment(np.where(barred, big, cost))
        matches = [(int(r), int(c)) for r, c in zip(rows, cols) if not barred[r, c]]
    matched_r = {r for r, _ in matches}
    matched_c = {c for _, c in matches}
    return (matches, [r for r in range(n_rows) if r not in matched_r],
            [c for c in range(n_cols) if c not in matched_c])


@dataclass(frozen=True)
class TrackLifeParams:
    """Track birth, confirmation and deletion (hysteresis by M-of-N)."""

    confirm_hits: int = 3        # M: hits needed in the last N frames to confirm. 1-20.
    confirm_window: int = 5      # N. 1-30.
    delete_misses_tentative: int = 2   # consecutive misses that kill a tentative track. 1-30.
    delete_misses_confirmed: int = 8   # consecutive misses that kill a confirmed track. 1-100.
    max_coast_s: float = 1.0     # longest time without an update before deletion, s. 0.1-10.

    def __post_init__(self) -> None:
        if not 1 <= self.confirm_hits <= self.confirm_window:
            raise ValueError(f'need 1 <= confirm_hits <= confirm_window, got '
                             f'{self.confirm_hits} of {self.confirm_window}')


TENTATIVE, CONFIRMED = 'tentative', 'confirmed'


@dataclass
class TrackLife:
    """Hit/miss history of one track and its M-of-N state."""

    params: TrackLifeParams
    status: str = TENTATIVE
    misses: int = 0
    last_update_time: float = 0.0
    history: deque = field(default_factory=deque)

    def record(self, hit: bool, time: float) -> None:
        self.history.append(hit)
        while len(self.history) > self.params.confirm_window:
            self.history.popleft()
        if hit:
            self.misses = 0
            self.last_update_time = time
            if self.status == TENTATIVE and sum(self.history) >= self.params.confirm_hits:
                self.status = CONFIRMED
        else:
            self.misses += 1

    def dead(self, time: float) -> bool:
        limit = (self.params.delete_misses_confirmed if self.status == CONFIRMED
                 else self.params.delete_misses_tentative)
        return self.misses >= limit or time - self.last_update_time > self.params.max_coast_s
