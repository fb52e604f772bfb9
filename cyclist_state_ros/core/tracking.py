"""Cyclist tracking in the current base_link: Kalman (constant velocity; an IMM of a steady and a
manoeuvring rider), UKF (coordinated turn) and particle filters behind one interface, ego-motion
compensation, and the multi-cyclist tracker.

Each frame: move every track into the new base_link by the ego's motion since the last frame
(odometry speed and yaw rate; a configured speed without odometry), predict, associate the frame's
cyclist measurements (Mahalanobis gate + Hungarian), update, and run the tracks' M-of-N life.
Velocities are over ground (ego motion removed), expressed in base_link axes.
"""
from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field, replace
import math
import sys
from typing import Protocol

import numpy as np
from filterpy.kalman import KalmanFilter, MerweScaledSigmaPoints, UnscentedKalmanFilter

from cyclist_state_ros.core.camera import CameraModel
from cyclist_state_ros.core.cyclist_association import (CONFIRMED, CyclistMeasurement,
                                                        PairingParams, TrackLife, TrackLifeParams,
                                                        associate, circular_mean, pair_wheels)
from cyclist_state_ros.core.types import (CyclistState, Ellipse, WHEEL_FRONT, WHEEL_REAR,
                                          WHEEL_UNKNOWN, WheelEllipse)
from cyclist_state_ros.core.wheel_geometry import (WheelGeometryParams, heading_candidates,
                                                   lean_from_tilt, wheels_on_ground, wrap_angle)

FILTERS = ('kalman', 'kalman_ct', 'particle')
GRAVITY = 9.81  # m/s^2
LEAN_HISTORY = 60  # frames of lean yaw rates a track keeps
# Updates after which a new track's velocity has left its prior: its speed changes and heading
# (and the lean read against it) mean something.
SETTLED_UPDATES = 6


@dataclass(frozen=True)
class FilterParams:
    """Motion models and filter settings (ranges are what the node accepts)."""

    filter: str = 'kalman'            # one of FILTERS
    # White acceleration noise of the UKF, and of a one-model Kalman or particle filter
    # (manoeuvre_accel_sigma 0), m/s^2 / sqrt(s). 0.01-10.
    accel_sigma: float = 0.5
    turn_accel_sigma: float = 0.05    # CT: white turn-rate noise, rad/s^2 / sqrt(s). 0.001-5.
    # The particle filter's own turn-rate noise: its particles pick up a turn sooner with more
    # (the UKF's CT model, with a Gaussian omega, turns riders beside the car into it instead).
    particle_turn_accel_sigma: float = 0.1   # rad/s^2 / sqrt(s). 0.001-5.
    # Chance that a position measured from fitted ellipses (FrameInput.support given) is an
    # outlier, a wrong fit or pairing: the particle filter's position likelihood is a Gaussian
    # with this floor (at its 3-std density), so no single one collapses the cloud onto it.
    # Ground truth's exact outlines get none. 0-0.5.
    particle_outlier_prob: float = 0.05
    # Kalman as an IMM pair, particles as jump-Markov modes: a steady rider's and a
    # manoeuvring rider's white acceleration noise, m/s^2 / sqrt(s) (0.01-10, 0-10);
    # manoeuvre_accel_sigma 0 = one model (accel_sigma).
    steady_accel_sigma: float = 0.1
    manoeuvre_accel_sigma: float = 0.8
    manoeuvre_switch_prob: float = 0.02   # chance per frame of switching model. 0.001-0.5.
    init_speed_sigma: float = 3.0     # prior std of a new track's speed, m/s. 0.1-20.
    # Across a new track's measured heading its velocity prior is only the heading's
    # uncertainty times init_speed_sigma, but at least this, m/s. 0.01-20.
    init_across_speed_sigma: float = 0.3
    # A heading noisier than this (rad) does not shape the velocity prior. 0-3.2.
    max_heading_sigma_for_prior: float = 0.5
    # Particles' largest speed; a new cloud's velocities are uniform over the disc of radius
    # max_speed / 2, m/s. 1-40.
    max_speed: float = 12.0
    n_particles: int = 2000           # particle filter size. 50-20000.
    ct_switch_updates: int = 4        # CT starts after this many CV updates (heading known). 2-50.
    heading_update: bool = True       # geometric heading (resolved by motion) as a measurement
    # Kalman: the axis-ratio heading (resolved by motion) is the heading measurement when it is
    # sharper than the rear->front one; particles: a pair's vector and axis ratios are weighed
    # separately.
    axis_ratio_heading_update: bool = True
    # The wheels measure the bicycle frame's heading, which a weaving rider swings about the
    # direction of the mean motion: this std is added to the heading measurement's, rad. 0-0.5.
    # The weave is correlated over a second or more, not independent per frame: a sharp
    # axis-ratio heading every frame would otherwise steer the velocity along it.
    heading_weave_sigma: float = 0.2
    min_speed_for_heading: float = 1.0  # below it, the heading is the geometric one, m/s. 0-5.
    half_wheelbase: float = 0.525     # single wheel -> cyclist centre offset, m. 0.2-1.
    seed: int = 0                     # particle filter random seed

    def __post_init__(self) -> None:
        if self.filter not in FILTERS:
            raise ValueError(f'filter must be one of {FILTERS}, got {self.filter!r}')
        if self.steady_accel_sigma <= 0 or self.manoeuvre_accel_sigma < 0:
            raise ValueError('steady_accel_sigma must be > 0 and manoeuvre_accel_sigma >= 0, got '
                             f'{self.steady_accel_sigma}, {self.manoeuvre_accel_sigma}')
        if 0 < self.manoeuvre_accel_sigma <= self.steady_accel_sigma:
            # The IMM's last model must be the quicker one (turn rates are measured on it).
            raise ValueError(f'manoeuvre_accel_sigma ({self.manoeuvre_accel_sigma}) must be 0 '
                             f'(one model) or > steady_accel_sigma ({self.steady_accel_sigma})')
        if not 0 < self.manoeuvre_switch_prob < 1:
            raise ValueError(f'manoeuvre_switch_prob must be in (0, 1), got '
                             f'{self.manoeuvre_switch_prob}')
        if not 0.0 <= self.particle_outlier_prob < 1.0:
            raise ValueError(f'particle_outlier_prob must be in [0, 1), got '
                             f'{self.particle_outlier_prob}')
        if self.n_particles < 10:
            raise ValueError(f'n_particles must be >= 10, got {self.n_particles}')


def ego_displacement(speed: float, yaw_rate: float, dt: float) -> tuple[float, float, float]:
    """Ego pose change (dx, dy, dyaw) over dt in the old base_link, constant speed and yaw rate."""
    dyaw = yaw_rate * dt
    if abs(yaw_rate) < 1e-6:
        return speed * dt, 0.0, dyaw
    return speed / yaw_rate * math.sin(dyaw), speed / yaw_rate * (1.0 - math.cos(dyaw)), dyaw


def systematic_resample(weights: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Systematic resampling indices: filterpy.monte_carlo.systematic_resample's draw, from our
    seeded generator rather than numpy's global one.

    Particle i is copied once for each point (u + j) / n below its cumulative weight and not
    below the one before. below[i] = ceil(cumulative[i] * n - u) points lie below particle i's
    cumulative weight, so point j goes to the number of particles with below <= j: a bincount's
    cumulative sum, O(n) where a search of every point costs a sort's comparisons (and
    np.repeat of the counts copies element by element).
    """
    n = len(weights)
    u = rng.random()
    cumulative = np.cumsum(weights)
    cumulative[-1] = 1.0  # round-off below 1 would drop the last points
    cumulative *= n
    cumulative -= u
    # >= 0, as u < 1; counts of n or more (round-off above 1) fall outside the first n.
    below = np.ceil(cumulative, out=cumulative).astype(np.intp)
    return np.bincount(below, minlength=n)[:n].cumsum()


def gaussian_samples(mean: np.ndarray, cov: np.ndarray, n: int,
                     rng: np.random.Generator) -> np.ndarray:
    """n draws of N(mean, cov); eigen-decomposed so a slightly indefinite cov (round-off) works."""
    evals, evecs = np.linalg.eigh(0.5 * (cov + cov.T))
    scale = evecs * np.sqrt(np.maximum(evals, 0.0))
    return mean + rng.standard_normal((n, len(mean))) @ scale.T


def _rot(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s], [s, c]])


def cos_sin_single(angle: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """cos and sin of float64 angles at single precision (error < 1e-6 for |angle| < 10).

    numpy's float32 trig is vectorised, its float64 trig calls libm per element: 5-6 times the
    time, and a fifth of a particle filter's. A particle cloud's spread or a 3 s path needs
    micrometres, not nanometres.
    """
    a = angle.astype(np.float32)
    return np.cos(a).astype(np.float64), np.sin(a).astype(np.float64)


def ct_step(heading: np.ndarray | float, speed: np.ndarray | float, omega: np.ndarray | float,
            dt: np.ndarray | float, single_precision_trig: bool = False
            ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Coordinated turn over dt: displacement (dx, dy) and new heading (arrays broadcast).

    The chord of the arc points along the mid-step heading and is speed * dt * sin(h) / h long
    for half the turn h: one formula for straight and turning motion, without the cancellation
    of speed / omega * (sin(end) - sin(start)) at small turn rates. single_precision_trig (array
    heading and omega): the trig of cos_sin_single, for a particle cloud.
    """
    half = 0.5 * omega * dt
    mid = heading + half
    if single_precision_trig:
        # np.sinc(x) = sin(pi x) / (pi x), 1 at 0, computed in x's float32
        chord = speed * dt * np.sinc(half.astype(np.float32) / np.float32(np.pi))
        cos_mid, sin_mid = cos_sin_single(mid)
    else:
        chord = speed * dt * np.sinc(half / np.pi)
        cos_mid, sin_mid = np.cos(mid), np.sin(mid)
    return chord * cos_mid, chord * sin_mid, heading + omega * dt


@dataclass
class MotionSamples:
    """Cyclist motion hypotheses: (n, 2) positions, (n,) heading, speed and turn rate."""

    xy: np.ndarray
    heading: np.ndarray
    speed: np.ndarray
    omega: np.ndarray


class CyclistFilter(Protocol):
    """What the tracker and the collision predictor need from a filter."""

    def predict(self, dt: float) -> None: ...
    def apply_ego_motion(self, dx: float, dy: float, dyaw: float) -> None: ...
    def innovation(self, meas: CyclistMeasurement) -> tuple[np.ndarray, np.ndarray]: ...
    def update(self, meas: CyclistMeasurement) -> None: ...
    def mean_cov(self) -> tuple[np.ndarray, np.ndarray]: ...  # (x, y, vx, vy), 4x4
    def heading(self) -> float: ...
    # The heading a turn rate is measured on: heading() unless a model reacts quicker.
    def responsive_heading(self) -> float: ...
    def mean_motion(self) -> MotionSamples: ...
    def samples(self, n: int, rng: np.random.Generator) -> MotionSamples: ...


def _heading_options(meas: CyclistMeasurement) -> tuple[np.ndarray, float]:
    """The headings a measurement allows and their std (empty when it has no heading cue)."""
    if math.isfinite(meas.heading):
        h = meas.heading
        opts = np.array([h, h + math.pi]) if meas.heading_mod_pi else np.array([h])
        return wrap_angle(opts), max(meas.heading_sigma, 0.02)
    if len(meas.candidates) and math.isfinite(meas.candidate_sigma):
        return meas.candidates, max(meas.candidate_sigma, 0.02)
    return np.zeros(0), math.inf


def resolve_heading(meas: CyclistMeasurement, reference: float,
                    reference_sigma: float = 0.0) -> tuple[float, float] | None:
    """The measured heading that the reference (direction of motion) picks, or None.

    With a reference_sigma the pick must be unambiguous: the closest option within a 3-sigma gate
    and every other option outside it; otherwise motion cannot yet tell the options apart.
    """
    opts, sigma = _heading_options(meas)
    if not len(opts):
        return None
    picked = _pick_option(opts, sigma, reference, reference_sigma)
    return None if picked is None else (picked, sigma)


def _pick_option(opts: np.ndarray, sigma: float, reference: float,
                 reference_sigma: float) -> float | None:
    """The option closest to the reference; with a reference_sigma > 0 only when it lies within
    a 3-sigma gate and every other option outside it (None otherwise)."""
    diff = np.abs(wrap_angle(opts - reference))
    order = np.argsort(diff)
    if reference_sigma > 0:
        gate = 3.0 * math.hypot(sigma, reference_sigma)
        if diff[order[0]] > gate or (len(opts) > 1 and diff[order[1]] < gate):
            return None
    return float(opts[order[0]])


def axis_ratio_heading(meas: CyclistMeasurement, reference: float,
                       reference_sigma: float) -> tuple[float, float] | None:
    """The heading of the wheels' axis ratios alone, and its std: each wheel's four candidates
    (|heading - bearing| = delta modulo pi) resolved by the reference (the track's heading), the
    clear picks fused. Far sharper than the rear->front vector for a rider seen nearly edge-on,
    where the ratio changes fastest with heading. None when no wheel's pick is clear."""
    angles, sigmas = [], []
    for bearing, delta, delta_sigma in zip(meas.wheel_bearing, meas.wheel_delta,
                                           meas.wheel_delta_sigma):
        if not (math.isfinite(bearing) and math.isfinite(delta) and math.isfinite(delta_sigma)):
            continue
        picked = _pick_option(heading_candidates(bearing, delta), delta_sigma, reference,
                              reference_sigma)
        if picked is not None:
            angles.append(picked)
            sigmas.append(float(delta_sigma))
    return circular_mean(angles, sigmas) if angles else None


def centre_measurement(meas: CyclistMeasurement, heading: float, heading_sigma: float,
                       half_wheelbase: float) -> tuple[np.ndarray, np.ndarray]:
    """The cyclist-centre measurement: a labelled single wheel moved half a wheelbase along the
    track's heading once that heading is known; otherwise the measurement as it is."""
    if (meas.n_wheels != 1 or meas.single_wheel_label == WHEEL_UNKNOWN
            or meas.single_wheel_cov is None or not heading_sigma < 0.5):
        return meas.xy, meas.cov
    u = np.array([math.cos(heading), math.sin(heading)])
    n = np.array([-u[1], u[0]])
    sign = -1.0 if meas.single_wheel_label == WHEEL_FRONT else 1.0
    xy = meas.xy + sign * half_wheelbase * u
    cov = (meas.single_wheel_cov + 0.1 ** 2 * np.outer(u, u)
           + (half_wheelbase * heading_sigma) ** 2 * np.outer(n, n))
    return xy, cov


def velocity_prior(meas: CyclistMeasurement, params: FilterParams) -> np.ndarray:
    """A new track's 2x2 velocity covariance (zero mean: the track starts standing still). A
    bicycle moves along its frame: with a measured heading (or its axis, modulo pi) the prior is
    init_speed_sigma along that axis and only the heading's uncertainty (and the weave) times
    init_speed_sigma across it; without a heading it is isotropic."""
    iso = np.eye(2) * params.init_speed_sigma ** 2
    if not math.isfinite(meas.heading):
        return iso
    angle_sigma = math.hypot(meas.heading_sigma, params.heading_weave_sigma)
    if not angle_sigma < params.max_heading_sigma_for_prior:
        return iso
    u = np.array([math.cos(meas.heading), math.sin(meas.heading)])
    n = np.array([-u[1], u[0]])
    across = params.init_speed_sigma * math.sin(min(angle_sigma, 0.5 * math.pi))
    return (params.init_speed_sigma ** 2 * np.outer(u, u)
            + max(across, params.init_across_speed_sigma) ** 2 * np.outer(n, n))


def _white_acceleration_q(dt: float, accel_sigma: float) -> np.ndarray:
    """Discrete white-noise acceleration over (x, y, vx, vy): [[dt^3/3, dt^2/2], [dt^2/2, dt]] q
    per axis."""
    q = accel_sigma ** 2
    qm = np.zeros((4, 4))
    qm[0, 0] = qm[1, 1] = q * dt ** 3 / 3
    qm[0, 2] = qm[2, 0] = qm[1, 3] = qm[3, 1] = q * dt ** 2 / 2
    qm[2, 2] = qm[3, 3] = q * dt
    return qm


def mahalanobis_2x2(y0: np.ndarray | float, y1: np.ndarray | float, s: np.ndarray
                    ) -> tuple[np.ndarray | float, float]:
    """(y^T s^-1 y, det s) of offsets y = (y0, y1) (floats, or arrays of many) and a 2x2 matrix,
    written out (numpy's solve and det cost more than the arithmetic on such sizes); (inf, 0)
    when s is singular."""
    (a, b), (c, d) = s.tolist()
    det = a * d - b * c
    if det == 0.0:
        return math.inf, 0.0
    return (d * y0 * y0 - (b + c) * y0 * y1 + a * y1 * y1) / det, det


def innovation_likelihood(kf: KalmanFilter) -> float:
    """kf.likelihood (the density of its last innovation) without scipy's per-call argument
    checks, which took a fifth of an IMM update; the 1- and 2-dimensional innovations (the
    heading's and the position's) in closed form."""
    y, s = np.atleast_1d(kf.y), np.atleast_2d(kf.S)
    if len(y) == 1:
        y0, det = float(y[0]), float(s[0, 0])
        d2 = y0 * y0 / det if det > 0 else 0.0
    elif len(y) == 2:
        d2, det = mahalanobis_2x2(*y.reshape(2).tolist(), s)
    else:
        return kf.likelihood
    if not det > 0:
        return kf.likelihood  # singular: filterpy's pseudo-inverse
    lh = math.exp(-0.5 * (d2 + math.log(det) + len(y) * math.log(2.0 * math.pi)))
    return lh if lh > 0.0 else sys.float_info.min


def _mixture(weights: np.ndarray, means: list[np.ndarray], covs: list[np.ndarray]
             ) -> tuple[np.ndarray, np.ndarray]:
    """Mean and covariance of a Gaussian mixture: sum w_k x_k, sum w_k (P_k + d_k d_k^T)."""
    xs = np.array(means)
    x = weights @ xs
    d = xs - x
    spread = (d.T * weights) @ d
    return x, (weights @ np.array(covs).reshape(len(covs), -1)).reshape(spread.shape) + spread


class ConstantVelocityKalman:
    """Kalman filter over (x, y, vx, vy) with white-acceleration noise (filterpy).

    With manoeuvre_accel_sigma > 0 it is an interacting-multiple-model (IMM) pair of such filters:
    a steady rider (steady_accel_sigma) and a manoeuvring one (turning, braking),
    mixed each step by the per-frame switch probability and weighted by how well each explains
    the positions and the measured heading. The steady model smooths the velocity over a long
    window (the best 1 s prediction of a weaving rider), the manoeuvring one follows a turn or a
    stop quickly.
    """

    def __init__(self, meas: CyclistMeasurement, params: FilterParams) -> None:
        self.params = params
        self.accel_sigmas = ([params.steady_accel_sigma, params.manoeuvre_accel_sigma]
                             if params.manoeuvre_accel_sigma > 0 else [params.accel_sigma])
        p0 = np.zeros((4, 4))
        p0[:2, :2] = meas.cov
        p0[2:, 2:] = velocity_prior(meas, params)
        self.models = []
        for _ in self.accel_sigmas:
            kf = KalmanFilter(dim_x=4, dim_z=2)
            kf.x = np.array([meas.xy[0], meas.xy[1], 0.0, 0.0])
            kf.P = p0.copy()
            kf.H = np.hstack([np.eye(2), np.zeros((2, 2))])
            self.models.append(kf)
        n = len(self.models)
        self.mu = np.array([1.0]) if n == 1 else np.array([0.5, 0.5])
        p = params.manoeuvre_switch_prob
        self.transition = np.array([[1.0]]) if n == 1 else np.array([[1 - p, p], [p, 1 - p]])
        self.x, self.P = self.models[0].x.copy(), p0.copy()
        self.last_heading = meas.heading if math.isfinite(meas.heading) else math.nan
        self.updates = 1

    def _combine(self) -> None:
        """The mixture's mean and covariance (the single model's when there is one)."""
        if len(self.models) == 1:
            self.x, self.P = self.models[0].x.copy(), self.models[0].P.copy()
            return
        self.x, self.P = _mixture(self.mu, [kf.x for kf in self.models],
                                  [kf.P for kf in self.models])

    def predict(self, dt: float) -> None:
        f = np.eye(4)
        f[0, 2] = f[1, 3] = dt
        if len(self.models) > 1:
            # IMM mixing: each model starts from the blend of all, weighted by the chance that
            # the rider was in that model and switched to this one.
            cbar = self.mu @ self.transition
            omega = self.transition * self.mu[:, None] / np.maximum(cbar, 1e-300)[None, :]
            xs, ps = [kf.x for kf in self.models], [kf.P for kf in self.models]
            for j, kf in enumerate(self.models):
                kf.x, kf.P = _mixture(omega[:, j], xs, ps)
            self.mu = cbar
        for kf, sigma in zip(self.models, self.accel_sigmas):
            kf.predict(F=f, Q=_white_acceleration_q(dt, sigma))
        self._combine()

    def apply_ego_motion(self, dx: float, dy: float, dyaw: float) -> None:
        r = _rot(-dyaw)
        a = np.zeros((4, 4))
        a[:2, :2] = a[2:, 2:] = r
        for kf in self.models:
            x = kf.x.copy()
            x[:2] -= (dx, dy)
            kf.x = a @ x
            kf.P = a @ kf.P @ a.T
        self._combine()
        if math.isfinite(self.last_heading):
            self.last_heading = float(wrap_angle(self.last_heading - dyaw))

    def _centre(self, meas: CyclistMeasurement) -> tuple[np.ndarray, np.ndarray]:
        return centre_measurement(meas, self.heading(), self.heading_sigma(),
                                  self.params.half_wheelbase)

    def innovation(self, meas: CyclistMeasurement) -> tuple[np.ndarray, np.ndarray]:
        xy, cov = self._centre(meas)
        return xy - self.x[:2], self.P[:2, :2] + cov

    def update(self, meas: CyclistMeasurement) -> None:
        xy, cov = self._centre(meas)
        likelihood = np.empty(len(self.models))
        for k, kf in enumerate(self.models):
            kf.update(xy, R=cov)
            likelihood[k] = innovation_likelihood(kf)
        if len(self.models) > 1:
            mu = self.mu * likelihood
            # Both models may explain a wild measurement equally badly: keep the weights.
            self.mu = mu / mu.sum() if mu.sum() > 0 else self.mu
        self._combine()
        self.updates += 1
        vx, vy = self.x[2:]
        speed = math.hypot(vx, vy)
        motion_heading = math.atan2(vy, vx)
        moving = speed > self.params.min_speed_for_heading
        if not moving:
            # Standing still: keep the geometric heading nearest to the last one.
            ref = self.last_heading if math.isfinite(self.last_heading) else 0.0
            resolved = resolve_heading(meas, ref)
            if resolved is not None:
                self.last_heading = resolved[0]
            return
        motion_sigma = self._motion_heading_sigma()
        resolved = resolve_heading(meas, motion_heading, motion_sigma)
        if self.params.axis_ratio_heading_update:
            # The axis ratios alone, resolved by the motion, when sharper than the pair heading
            # (a rider seen nearly edge-on, whose rear->front vector is mostly range noise).
            ratio = axis_ratio_heading(meas, motion_heading, motion_sigma)
            if ratio is not None and (resolved is None or ratio[1] < resolved[1]):
                resolved = ratio
        if resolved is None:
            self.last_heading = motion_heading
            return
        self.last_heading = resolved[0]
        if not self.params.heading_update:
            return
        # EKF-style update of the velocity direction, linearised at each model's velocity.
        r = resolved[1] ** 2 + self.params.heading_weave_sigma ** 2
        likelihood = np.full(len(self.models), math.nan)
        for k, kf in enumerate(self.models):
            mvx, mvy = kf.x[2:]
            s2 = mvx * mvx + mvy * mvy
            if s2 < 1e-6:
                continue  # no direction to update (nor to weigh this model by)
            h = np.array([[0.0, 0.0, -mvy / s2, mvx / s2]])
            innovation = float(wrap_angle(resolved[0] - math.atan2(mvy, mvx)))
            kf.update(np.array([h[0] @ kf.x + innovation]), R=np.array([[r]]), H=h)
            likelihood[k] = innovation_likelihood(kf)
        if len(self.models) > 1 and np.all(np.isfinite(likelihood)):
            # The heading weighs the models too: a frame turned beyond the weave is a manoeuvre.
            mu = self.mu * likelihood
            self.mu = mu / mu.sum() if mu.sum() > 0 else self.mu
        self._combine()

    def _motion_heading_sigma(self) -> float:
        vx, vy = self.x[2:]
        s2 = max(vx * vx + vy * vy, 1e-6)
        j = np.array([-vy / s2, vx / s2])
        return float(math.sqrt(max(j @ self.P[2:, 2:] @ j, 0.0)))

    def heading_sigma(self) -> float:
        vx, vy = self.x[2:]
        if math.hypot(vx, vy) > self.params.min_speed_for_heading:
            return min(self._motion_heading_sigma(), math.pi)
        return math.pi

    def mean_cov(self) -> tuple[np.ndarray, np.ndarray]:
        return self.x.copy(), self.P.copy()

    def heading(self) -> float:
        vx, vy = self.x[2:]
        if math.hypot(vx, vy) > self.params.min_speed_for_heading or not math.isfinite(
                self.last_heading):
            return math.atan2(vy, vx)
        return self.last_heading

    def responsive_heading(self) -> float:
        """The heading of the quickest model (the manoeuvring one of an IMM): a turn rate is
        measured on it, without the steady model's lag at the start of a turn."""
        vx, vy = self.models[-1].x[2:]
        if math.hypot(vx, vy) > self.params.min_speed_for_heading:
            return math.atan2(vy, vx)
        return self.heading()

    def mean_motion(self) -> MotionSamples:
        x = self.x
        return MotionSamples(x[None, :2].copy(), np.array([math.atan2(x[3], x[2])]),
                             np.array([math.hypot(x[2], x[3])]), np.zeros(1))

    def samples(self, n: int, rng: np.random.Generator) -> MotionSamples:
        s = gaussian_samples(self.x, self.P, n, rng)
        return MotionSamples(s[:, :2], np.arctan2(s[:, 3], s[:, 2]), np.hypot(s[:, 2], s[:, 3]),
                             np.zeros(n))


def _psd_sqrt(p: np.ndarray) -> np.ndarray:
    """U with U^T U = p (rows are the sigma-point offsets), tolerant of round-off indefiniteness."""
    evals, evecs = np.linalg.eigh(0.5 * (p + p.T))
    return np.sqrt(np.maximum(evals, 1e-12))[:, None] * evecs.T


def _ct_fx(x: np.ndarray, dt: float) -> np.ndarray:
    dx, dy, heading = ct_step(x[2], x[3], x[4], dt)
    return np.array([x[0] + dx, x[1] + dy, heading, x[3], x[4]])


def _ct_residual_x(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    d = a - b
    d[2] = wrap_angle(d[2])
    return d


def _ct_mean_x(sigmas: np.ndarray, wm: np.ndarray) -> np.ndarray:
    x = wm @ sigmas
    x[2] = math.atan2(float(wm @ np.sin(sigmas[:, 2])), float(wm @ np.cos(sigmas[:, 2])))
    return x


def _residual_z_heading(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    d = np.asarray(a, dtype=float) - b
    if len(d) > 2:
        d[2] = wrap_angle(d[2])
    return d


def _mean_z(sigmas: np.ndarray, wm: np.ndarray) -> np.ndarray:
    z = wm @ sigmas
    if sigmas.shape[1] > 2:
        z[2] = math.atan2(float(wm @ np.sin(sigmas[:, 2])), float(wm @ np.cos(sigmas[:, 2])))
    return z


class CoordinatedTurnUnscented:
    """UKF over (x, y, heading, speed, turn rate), started from a CV Kalman once it has a velocity.

    The coordinated-turn model cannot be initialised without a heading, so the first
    ct_switch_updates updates run the constant-velocity filter; its state then seeds the UKF.
    """

    def __init__(self, meas: CyclistMeasurement, params: FilterParams) -> None:
        self.params = params
        self.cv: ConstantVelocityKalman | None = ConstantVelocityKalman(meas, params)
        self.ukf: UnscentedKalmanFilter | None = None

    def _switch(self) -> None:
        x4, p4 = self.cv.mean_cov()
        vx, vy = x4[2:]
        speed = math.hypot(vx, vy)
        heading = self.cv.heading()
        # Jacobian of (heading, speed) w.r.t. (vx, vy) at the current velocity.
        s2 = max(speed, 0.3)
        j = np.zeros((5, 4))
        j[0, 0] = j[1, 1] = 1.0
        j[2, 2:] = (-vy / s2 ** 2, vx / s2 ** 2)
        j[3, 2:] = (vx / s2, vy / s2)
        p5 = j @ p4 @ j.T
        p5[2, 2] = min(p5[2, 2] + 0.05 ** 2, math.pi ** 2)
        p5[4, 4] = 0.2 ** 2
        points = MerweScaledSigmaPoints(5, alpha=0.3, beta=2.0, kappa=0.0,
                                        sqrt_method=_psd_sqrt, subtract=_ct_residual_x)
        ukf = UnscentedKalmanFilter(dim_x=5, dim_z=2, dt=0.1, hx=lambda x: x[:2], fx=_ct_fx,
                                    points=points, x_mean_fn=_ct_mean_x, z_mean_fn=_mean_z,
                                    residual_x=_ct_residual_x, residual_z=_residual_z_heading)
        ukf.x = np.array([x4[0], x4[1], heading, speed, 0.0])
        ukf.P = 0.5 * (p5 + p5.T) + 1e-9 * np.eye(5)
        self.ukf, self.cv = ukf, None

    def predict(self, dt: float) -> None:
        if self.cv is not None:
            self.cv.predict(dt)
            return
        q = np.zeros((5, 5))
        a2, w2 = self.params.accel_sigma ** 2, self.params.turn_accel_sigma ** 2
        q[0, 0] = q[1, 1] = a2 * dt ** 3 / 3
        q[3, 3] = a2 * dt
        q[2, 2] = w2 * dt ** 3 / 3
        q[2, 4] = q[4, 2] = w2 * dt ** 2 / 2
        q[4, 4] = w2 * dt
        self.ukf.Q = q
        self.ukf.predict(dt=dt)

    def apply_ego_motion(self, dx: float, dy: float, dyaw: float) -> None:
        if self.cv is not None:
            self.cv.apply_ego_motion(dx, dy, dyaw)
            return
        a = np.eye(5)
        a[:2, :2] = _rot(-dyaw)
        x = self.ukf.x.copy()
        x[:2] = a[:2, :2] @ (x[:2] - (dx, dy))
        x[2] = wrap_angle(x[2] - dyaw)
        self.ukf.x = x
        self.ukf.P = a @ self.ukf.P @ a.T

    def heading_sigma(self) -> float:
        if self.cv is not None:
            return self.cv.heading_sigma()
        return float(min(math.sqrt(max(self.ukf.P[2, 2], 0.0)), math.pi))

    def innovation(self, meas: CyclistMeasurement) -> tuple[np.ndarray, np.ndarray]:
        if self.cv is not None:
            return self.cv.innovation(meas)
        xy, cov = centre_measurement(meas, self.heading(), self.heading_sigma(),
                                     self.params.half_wheelbase)
        return xy - self.ukf.x[:2], self.ukf.P[:2, :2] + cov

    def update(self, meas: CyclistMeasurement) -> None:
        if self.cv is not None:
            self.cv.update(meas)
            if self.cv.updates >= self.params.ct_switch_updates:
                self._switch()
            return
        x = self.ukf.x
        xy, cov = centre_measurement(meas, self.heading(), self.heading_sigma(),
                                     self.params.half_wheelbase)
        resolved = None
        # Below min speed (or reversed, which the UKF's speed may drift to) motion cannot tell.
        if self.params.heading_update and x[3] > self.params.min_speed_for_heading:
            resolved = resolve_heading(meas, float(x[2]), self.heading_sigma())
        if resolved is None:
            self.ukf.update(xy, R=cov, hx=lambda s: s[:2])
        else:
            r = np.zeros((3, 3))
            r[:2, :2] = cov
            r[2, 2] = resolved[1] ** 2 + self.params.heading_weave_sigma ** 2
            self.ukf.update(np.array([xy[0], xy[1], resolved[0]]), R=r, hx=lambda s: s[:3])
        self.ukf.x[2] = wrap_angle(self.ukf.x[2])
        self.ukf.P = 0.5 * (self.ukf.P + self.ukf.P.T)

    def _cv_state(self) -> tuple[np.ndarray, np.ndarray]:
        x, p = self.ukf.x, self.ukf.P
        c, s = math.cos(x[2]), math.sin(x[2])
        j = np.zeros((4, 5))
        j[0, 0] = j[1, 1] = 1.0
        j[2, 2], j[2, 3] = -x[3] * s, c
        j[3, 2], j[3, 3] = x[3] * c, s
        return np.array([x[0], x[1], x[3] * c, x[3] * s]), j @ p @ j.T

    def mean_cov(self) -> tuple[np.ndarray, np.ndarray]:
        return self.cv.mean_cov() if self.cv is not None else self._cv_state()

    def heading(self) -> float:
        if self.cv is not None:
            return self.cv.heading()
        x = self.ukf.x
        return float(wrap_angle(x[2] + (math.pi if x[3] < 0 else 0.0)))

    def responsive_heading(self) -> float:
        return self.heading()

    def mean_motion(self) -> MotionSamples:
        if self.cv is not None:
            return self.cv.mean_motion()
        x = self.ukf.x
        return MotionSamples(x[None, :2].copy(), x[2:3].copy(), x[3:4].copy(), x[4:5].copy())

    def samples(self, n: int, rng: np.random.Generator) -> MotionSamples:
        if self.cv is not None:
            return self.cv.samples(n, rng)
        s = gaussian_samples(self.ukf.x, self.ukf.P, n, rng)
        return MotionSamples(s[:, :2], s[:, 2], s[:, 3], s[:, 4])


# Roughening std of x, y (m), heading (rad, for a particle of 4 m/s or less), speed (m/s) and
# turn rate (rad/s), as a column against the particle rows.
_ROUGHENING_SIGMAS = np.array([[0.04], [0.04], [0.04], [0.1], [0.02]])


def robust_likelihood(residual: np.ndarray, sigma: np.ndarray | float) -> np.ndarray:
    """Likelihood (up to a factor) of residuals under 0.9 N(0, sigma) plus a 0.1 floor.

    Normalised per sigma: where sigma differs between particles, a broad one must not score as
    well as a sharp one that predicts as closely.
    """
    # 0.9 exp(-(r / sigma)^2 / 2) / sigma + 0.1, in one buffer (particle-sized arrays).
    z = np.divide(residual, sigma)
    np.square(z, out=z)
    z *= -0.5
    np.exp(z, out=z)
    z *= 0.9
    z /= sigma
    z += 0.1
    return z


class CoordinatedTurnParticle:
    """Particle filter over (x, y, heading, speed, turn rate).

    It weighs the axis-ratio cue of each wheel directly (no need to pick among the four heading
    candidates), and the rear->front heading modulo pi when the wheels are unlabelled; systematic
    resampling with a little roughening when the effective size halves. With
    manoeuvre_accel_sigma > 0 each particle also carries the Kalman IMM's two modes (jump
    Markov): a steady rider's speed noise or a manoeuvring one's, switching with
    manoeuvre_switch_prob per frame. One speed noise for all had to be the compromise between
    a steady rider's speed (smoothed over a long window) and a braking one's.
    """

    def __init__(self, meas: CyclistMeasurement, params: FilterParams,
                 rng: np.random.Generator) -> None:
        self.params = params
        self.rng = rng
        n = params.n_particles
        # Rows x, y, heading, speed, turn rate: each a contiguous array of the n particles.
        p = np.empty((5, n))
        p[:2] = gaussian_samples(meas.xy, meas.cov, n, rng).T
        if math.isfinite(meas.heading):
            h = meas.heading + rng.normal(0.0, max(meas.heading_sigma, 0.05), n)
            if meas.heading_mod_pi:
                h += np.pi * (rng.random(n) < 0.5)
        elif len(meas.candidates):
            h = rng.choice(meas.candidates, n) + rng.normal(0.0, min(meas.candidate_sigma, 1.0), n)
        else:
            h = rng.uniform(-np.pi, np.pi, n)
        # Half the cloud ignores the first heading cue: a wrong candidate must not starve the
        # right heading of particles before motion shows it.
        spread = rng.random(n) < 0.5
        h = np.where(spread, rng.uniform(-np.pi, np.pi, n), h)
        p[2] = wrap_angle(h)
        # Speeds with density proportional to speed: the velocities are then uniform over the
        # disc of radius max_speed / 2. Uniform speeds put as many particles below 1 m/s as
        # between 5 and 6; where only the position across the line of sight is sharp (a far
        # rider) the slow ones, whose position a heading error moves least, won, and a far
        # oncoming rider's speed came out a third of the truth (canonical multi_100).
        p[3] = params.max_speed / 2 * np.sqrt(rng.random(n))
        p[4] = rng.normal(0.0, 0.1, n)
        self.p = p
        self.w = np.full(n, 1.0 / n)
        self.manoeuvring = (rng.random(n) < 0.5 if params.manoeuvre_accel_sigma > 0
                            else np.zeros(n, dtype=bool))
        self._cache: tuple[np.ndarray, np.ndarray] | None = None
        self._trig: tuple[np.ndarray, np.ndarray] | None = None

    def predict(self, dt: float) -> None:
        n = self.p.shape[1]
        rng = self.rng
        sd = math.sqrt(max(dt, 1e-6))
        prm = self.params
        if prm.manoeuvre_accel_sigma > 0:
            self.manoeuvring ^= rng.random(n) < prm.manoeuvre_switch_prob
            accel_sigma = np.where(self.manoeuvring, prm.manoeuvre_accel_sigma,
                                   prm.steady_accel_sigma)
        else:
            accel_sigma = np.full(n, prm.accel_sigma)
        # One draw for both noises: the stream's values, in the order two draws took them.
        speed_noise, omega_noise = rng.standard_normal((2, n))
        speed_noise *= accel_sigma * sd
        omega_noise *= self.params.particle_turn_accel_sigma * sd
        # Integrate the noise over the step (half at the start) so positions spread like CV's.
        p = self.p
        speed = np.maximum(p[3] + 0.5 * speed_noise, 0.0)
        omega = p[4] + 0.5 * omega_noise
        dx, dy, h = ct_step(p[2], speed, omega, dt, single_precision_trig=True)
        p[0] += dx
        p[1] += dy
        p[2] = wrap_angle(h)
        p[3] = np.clip(speed + 0.5 * speed_noise, 0.0, self.params.max_speed)
        p[4] = np.clip(omega + 0.5 * omega_noise, -1.5, 1.5)
        self._cache = self._trig = None

    def apply_ego_motion(self, dx: float, dy: float, dyaw: float) -> None:
        c, s = math.cos(dyaw), math.sin(dyaw)  # rotation by -dyaw, row by row
        x, y = self.p[0] - dx, self.p[1] - dy
        self.p[0] = c * x + s * y
        self.p[1] = c * y - s * x
        self.p[2] = wrap_angle(self.p[2] - dyaw)
        self._cache = self._trig = None

    def _heading_trig(self) -> tuple[np.ndarray, np.ndarray]:
        # The moments before an update, the update and the moments after it (unless it
        # resamples) all need these of the same headings.
        if self._trig is None:
            self._trig = cos_sin_single(self.p[2])
        return self._trig

    def _moments(self) -> tuple[np.ndarray, np.ndarray]:
        if self._cache is None:
            p = self.p
            cos_h, sin_h = self._heading_trig()
            s = np.empty((4, p.shape[1]))  # written in place: np.stack copies once more
            s[:2] = p[:2]
            np.multiply(p[3], cos_h, out=s[2])
            np.multiply(p[3], sin_h, out=s[3])
            mean = s @ self.w
            d = s - mean[:, None]
            self._cache = (mean, (d * self.w) @ d.T)
        return self._cache

    def innovation(self, meas: CyclistMeasurement) -> tuple[np.ndarray, np.ndarray]:
        mean, cov = self._moments()
        return meas.xy - mean[:2], cov[:2, :2] + meas.cov

    def _position_loglik(self, meas: CyclistMeasurement) -> np.ndarray:
        gaussian = self._gaussian_position_loglik(meas)
        if meas.outlier_prob <= 0.0:
            return gaussian
        # 4.5 = half of 3 std squared: beyond 3 std every particle explains it alike.
        return np.logaddexp(math.log1p(-meas.outlier_prob) + gaussian,
                            math.log(meas.outlier_prob) - 4.5)

    @staticmethod
    def _squared_distances(x: np.ndarray, y: np.ndarray, cov: np.ndarray) -> np.ndarray:
        d2, det = mahalanobis_2x2(x, y, cov)
        if det == 0.0:  # an error, as np.linalg.inv's was: not a cloud of NaN weights
            raise np.linalg.LinAlgError(f'singular position covariance {cov.tolist()}')
        return d2

    def _gaussian_position_loglik(self, meas: CyclistMeasurement) -> np.ndarray:
        x, y = self.p[0] - meas.xy[0], self.p[1] - meas.xy[1]
        if meas.n_wheels != 1 or meas.single_wheel_cov is None:
            return -0.5 * self._squared_distances(x, y, meas.cov)
        # A single wheel: each particle predicts where that wheel is from its own heading.
        offset = self.params.half_wheelbase
        cos_h, sin_h = self._heading_trig()
        ux, uy = offset * cos_h, offset * sin_h
        cov = meas.single_wheel_cov + 0.1 ** 2 * np.eye(2)
        signs = {WHEEL_FRONT: (1.0,), WHEEL_REAR: (-1.0,)}.get(meas.single_wheel_label,
                                                               (1.0, -1.0))
        terms = [-0.5 * self._squared_distances(x + sign * ux, y + sign * uy, cov)
                 for sign in signs]
        return terms[0] if len(terms) == 1 else np.logaddexp(*terms)

    def update(self, meas: CyclistMeasurement) -> None:
        loglik = self._position_loglik(meas)
        h = self.p[2]
        # With axis_ratio_heading_update a pair weighs its vector and each wheel's axis ratio
        # as the independent cues they are (the fused heading would count the ratios twice).
        separate = (self.params.axis_ratio_heading_update and math.isfinite(meas.vector_heading)
                    and len(meas.wheel_ratio))
        pair_heading, pair_sigma = ((meas.vector_heading, meas.vector_sigma) if separate
                                    else (meas.heading, meas.heading_sigma))
        weave = self.params.heading_weave_sigma
        ratio_weave = weave if self.params.axis_ratio_heading_update else 0.0
        # The heading cues' likelihoods multiplied, then one log: each lies in [0.1, 45.1]
        # (sigma >= 0.02), so their product cannot overflow.
        heading_lik: np.ndarray | None = None
        if self.params.heading_update:
            if math.isfinite(pair_heading):
                diff = wrap_angle(h - pair_heading)
                if meas.heading_mod_pi:
                    diff = wrap_angle(2.0 * diff) / 2.0
                sigma = math.hypot(max(pair_sigma, 0.05), weave)
                # Mixed with a uniform floor: a wrong pair vector must not kill the right
                # particles.
                heading_lik = robust_likelihood(diff, sigma)
            if separate or not math.isfinite(pair_heading):
                # sin and cos of h - bearing from h's own, once for every wheel.
                cos_h, sin_h = self._heading_trig()
                for b, q, qs, ce in zip(meas.wheel_bearing, meas.wheel_ratio,
                                        meas.wheel_ratio_sigma, meas.wheel_cos_elevation):
                    cb, sb = math.cos(b), math.sin(b)
                    pred = ce * np.abs(sin_h * cb - cos_h * sb)
                    # The weave turns the frame about the motion: in ratio units, per particle.
                    # (np.hypot would call libm per particle.)
                    spread = ratio_weave * ce * (cos_h * cb + sin_h * sb)
                    sigma = np.sqrt(max(qs, 0.02) ** 2 + spread * spread)
                    lik = robust_likelihood(pred - q, sigma)
                    if heading_lik is None:
                        heading_lik = lik
                    else:
                        heading_lik *= lik
        if heading_lik is not None:
            loglik += np.log(heading_lik)
        logw = np.log(np.maximum(self.w, 1e-300)) + loglik
        logw -= logw.max()
        w = np.exp(logw)
        self.w = w / w.sum()
        n = len(self.w)
        if 1.0 / np.sum(self.w ** 2) < n / 2:
            idx = systematic_resample(self.w, self.rng)
            self.p = p = self.p.take(idx, axis=1)  # a fifth of p[:, idx]'s time
            self._trig = None
            self.manoeuvring = self.manoeuvring[idx]
            self.w = np.full(n, 1.0 / n)
            # Roughening keeps the cloud from collapsing onto a few copies. Half these sizes
            # left the 1 s prediction error 5-10 % higher (random tuning seeds), a cloud-scaled
            # kernel (regularised PF) did no better. The heading's jitter moves a particle
            # across its path in proportion to its speed: capped at a 4 m/s particle's, so
            # that where that position is sharp (a far rider) fast particles are not the ones
            # it thins out.
            jitter = self.rng.standard_normal((5, n))
            jitter *= _ROUGHENING_SIGMAS
            jitter[2] *= np.minimum(1.0, 4.0 / np.maximum(p[3], 1e-6))
            p[:2] += jitter[:2]
            p[2] = wrap_angle(p[2] + jitter[2])
            p[3] = np.maximum(p[3] + jitter[3], 0.0)
            p[4] += jitter[4]
        self._cache = None

    def mean_cov(self) -> tuple[np.ndarray, np.ndarray]:
        mean, cov = self._moments()
        return mean.copy(), cov.copy()

    def heading(self) -> float:
        mean, _ = self._moments()
        if math.hypot(mean[2], mean[3]) > self.params.min_speed_for_heading:
            return math.atan2(mean[3], mean[2])
        cos_h, sin_h = self._heading_trig()
        return math.atan2(float(self.w @ sin_h), float(self.w @ cos_h))

    def responsive_heading(self) -> float:
        return self.heading()

    def mean_motion(self) -> MotionSamples:
        mean, _ = self._moments()
        omega = float(self.w @ self.p[4])
        return MotionSamples(mean[None, :2].copy(), np.array([math.atan2(mean[3], mean[2])]),
                             np.array([math.hypot(mean[2], mean[3])]), np.array([omega]))

    def samples(self, n: int, rng: np.random.Generator) -> MotionSamples:
        # rng.choice(len(w), n, p=w)'s own algorithm, the same indices from the same stream,
        # without its checks of w (half its time).
        cdf = np.cumsum(self.w)
        cdf /= cdf[-1]
        s = self.p.take(cdf.searchsorted(rng.random(n), side='right'), axis=1)
        return MotionSamples(s[:2].T.copy(), s[2], s[3], s[4])


def make_filter(meas: CyclistMeasurement, params: FilterParams,
                rng: np.random.Generator) -> CyclistFilter:
    if params.filter == 'kalman':
        return ConstantVelocityKalman(meas, params)
    if params.filter == 'kalman_ct':
        return CoordinatedTurnUnscented(meas, params)
    return CoordinatedTurnParticle(meas, params, rng)


def _inverse_variance_mean(values: np.ndarray, sigmas: np.ndarray) -> tuple[float, float]:
    """Inverse-variance weighted mean of independent estimates and its std."""
    w = 1.0 / np.asarray(sigmas, dtype=float) ** 2
    return float(w @ np.asarray(values, dtype=float) / w.sum()), 1.0 / math.sqrt(float(w.sum()))


@dataclass(frozen=True)
class LeanTurn:
    """A track's yaw rate from the bicycle's lean (rad/s; std inf without a lean this frame) and
    the rider's weave: the spread of the lean yaw rates in the frames before the current run of
    leans to one side, beyond their noise (inf when fewer than 3), and how many frames that is.
    swing: the heading change the current run amounts to (rad, the integral of its yaw rates);
    weave_swing: the largest of the runs the other way reaching into those frames (inf when
    fewer than 3)."""

    omega: float = 0.0
    sigma: float = math.inf
    weave: float = math.inf
    weave_frames: int = 0
    swing: float = 0.0
    weave_swing: float = math.inf


@dataclass(frozen=True)
class TrackerParams:
    """Everything the multi-cyclist tracker is configured with."""

    filter: FilterParams = field(default_factory=FilterParams)
    geometry: WheelGeometryParams = field(default_factory=WheelGeometryParams)
    pairing: PairingParams = field(default_factory=PairingParams)
    life: TrackLifeParams = field(default_factory=TrackLifeParams)
    gate_chi2: float = 13.8           # association gate on the squared Mahalanobis distance. 1-100.
    max_dt: float = 2.0               # a longer gap between frames restarts the tracks, s. 0.1-60.
    default_ego_speed: float = 0.0    # ego speed without odometry, m/s. 0-70.


@dataclass
class Track:
    id: str
    filter: CyclistFilter
    life: TrackLife
    n_wheels: int = 0
    # (time, filtered speed) after each update: the along-track acceleration (a braking cyclist)
    # that the constant-velocity and turn models do not carry.
    speed_history: deque = field(default_factory=lambda: deque(maxlen=8))
    # (time, heading in a frame fixed to the road: base_link heading + the ego's yaw since the
    # track began) after each update: the turn a constant-velocity filter does not carry.
    heading_history: deque = field(default_factory=lambda: deque(maxlen=8))
    ego_yaw: float = 0.0  # the ego's accumulated yaw since the track began, rad
    updates: int = 1
    # (time, yaw rate, its std) from the wheels' lean after each update where the lean is seen
    # (a rider seen nearly head-on or from behind): a steady turn leans the bicycle by
    # tan(lean) = v omega / g at once, long before the heading has changed.
    lean_history: deque = field(default_factory=lambda: deque(maxlen=LEAN_HISTORY))

    @property
    def confirmed(self) -> bool:
        return self.life.status == CONFIRMED

    def record_speed(self, time: float) -> None:
        self.updates += 1
        if self.updates <= SETTLED_UPDATES:
            return  # a new track's speed is still converging from its prior, not accelerating
        mean, _ = self.filter.mean_cov()
        self.speed_history.append((time, math.hypot(mean[2], mean[3])))
        heading = self.filter.responsive_heading()
        self.heading_history.append((time, heading + self.ego_yaw))

    def record_lean(self, time: float, meas: CyclistMeasurement, min_speed: float) -> None:
        if self.updates <= SETTLED_UPDATES or not len(meas.wheel_tilt):
            return  # the heading the lean is read against is still converging
        mean, _ = self.filter.mean_cov()
        speed = math.hypot(mean[2], mean[3])
        if speed < min_speed or speed <= 0.0:
            return  # min_speed_for_heading may be 0: a standstill has no lean yaw rate
        lean, sigma = lean_from_tilt(meas.wheel_tilt, meas.wheel_tilt_sigma, meas.wheel_lean_basis,
                                     self.filter.heading())
        ok = np.isfinite(lean) & np.isfinite(sigma)
        if not ok.any():
            return
        phi, phi_sigma = _inverse_variance_mean(lean[ok], sigma[ok])
        omega = GRAVITY * math.tan(phi) / speed
        omega_sigma = GRAVITY * phi_sigma / (math.cos(phi) ** 2 * speed)
        self.lean_history.append((time, omega, omega_sigma))

    def lean_turn_rate(self, window: int = 2, weave_window: int = 20,
                       max_age_s: float = 0.0) -> LeanTurn:
        """The yaw rate the last `window` leans say and the rider's own weave before it; none
        when the last lean is more than max_age_s older than the track's last update (an
        update without a lean: a detection box's inscribed ellipse, a rider turned side on)."""
        if (len(self.lean_history) < window
                or self.lean_history[-1][0] < self.life.last_update_time - max_age_s - 1e-9):
            return LeanTurn()
        hist = np.array(self.lean_history)
        omegas, sigmas = hist[:, 1], hist[:, 2]
        omega, sigma = _inverse_variance_mean(omegas[-window:], sigmas[-window:])
        # A turn is a run of leans to one side: its own yaw rates are not the weave. A weave's
        # run is the current half swing, with the swings the other way before it.
        significant = np.abs(omegas) > sigmas
        side = np.sign(omegas) * math.copysign(1.0, omega)  # +1 this way, -1 the other
        along = significant & (side > 0)
        start = len(omegas) - window
        while start > 0 and along[start - 1]:
            start -= 1
        first = max(start - weave_window, 0)
        before, noise = omegas[first:start], sigmas[first:start]
        heading_change = omegas * _frame_spans(hist[:, 0])
        swing = float(np.sum(heading_change[start:]))
        if len(before) < 3:
            return LeanTurn(omega, sigma, swing=swing)
        weave = math.sqrt(max(float(np.var(before) - np.mean(noise ** 2)), 0.0))
        # The weave's swings are the runs the other way (a weave alternates; a same-sign run
        # before a weak frame may be this very turn), counted in full where they reach back
        # before the window (one cut off by the start of the history, twice what was seen).
        other_way = significant[:start] & (side[:start] < 0)
        return LeanTurn(omega, sigma, weave, len(before), swing,
                        _largest_swing(heading_change[:start], other_way, first))

    def acceleration(self, window: int = 8, min_span_s: float = 0.3) -> tuple[float, float]:
        """Least-squares slope of the last `window` speeds and its std (0, inf when too few)."""
        return _slope(self.speed_history, window, min_span_s)

    def turn_rate(self, window: int = 8, min_span_s: float = 0.3) -> tuple[float, float]:
        """Least-squares slope of the last `window` (unwrapped) headings, rad/s, and its std."""
        if len(self.heading_history) < 4:
            return 0.0, math.inf
        recent = list(self.heading_history)[-max(window, 4):]
        unwrapped = [recent[0]]
        for t, h in recent[1:]:  # np.unwrap: each step taken the short way round
            unwrapped.append((t, unwrapped[-1][1] + wrap_angle(h - unwrapped[-1][1])))
        return _slope(unwrapped, window, min_span_s)


def _frame_spans(times: np.ndarray, max_span_s: float = 0.3) -> np.ndarray:
    """The time each of a series' samples stands for: the gap since the one before (the first
    takes the second's), capped where frames were missed for long (swings are only compared
    with each other, so the cap only keeps one long gap from outweighing a swing)."""
    if len(times) < 2:
        return np.full(len(times), max_span_s)
    gaps = np.diff(times)
    return np.minimum(np.concatenate([gaps[:1], gaps]), max_span_s)


def _largest_swing(values: np.ndarray, in_run: np.ndarray, first: int) -> float:
    """Largest |sum| over the runs of in_run values that reach index `first` or later (0 when
    there are none). A run from index 0 may have begun before the history: as much again as
    was seen is taken for its unseen part (half a run seen is the median, at a random phase)."""
    best = 0.0
    k, n = 0, len(values)
    while k < n:
        if not in_run[k]:
            k += 1
            continue
        end = k
        while end < n and in_run[end]:
            end += 1
        if end > first:
            best = max(best, abs(float(np.sum(values[k:end]))) * (2.0 if k == 0 else 1.0))
        k = end
    return best


def _slope(history, window: int, min_span_s: float) -> tuple[float, float]:
    """Least-squares slope of (time, value) pairs (the last `window`) and its std."""
    if len(history) < 4:
        return 0.0, math.inf
    # Plain floats: numpy's per-call overhead is most of the time on a handful of points.
    recent = list(history)[-max(window, 4):]
    t, v = [p[0] for p in recent], [p[1] for p in recent]
    if t[-1] - t[0] < min_span_s:
        return 0.0, math.inf
    n = len(t)
    t_mean, v_mean = sum(t) / n, sum(v) / n
    tc, vc = [x - t_mean for x in t], [y - v_mean for y in v]
    stt = sum(x * x for x in tc)
    slope = sum(x * y for x, y in zip(tc, vc)) / stt
    rss = sum((y - slope * x) ** 2 for x, y in zip(tc, vc))
    sigma = math.sqrt(max(rss / max(n - 2, 1), 1e-4) / stt)
    return slope, sigma


@dataclass
class FrameInput:
    """One frame's wheel ellipses with the optional front/rear labels, detector groups,
    which of them are detection boxes' inscribed ellipses (WheelEllipse.from_box) and the
    fitter's support of each (None: exact outlines, as the ground truth's)."""

    ellipses: list[Ellipse]
    labels: np.ndarray | None = None
    groups: np.ndarray | None = None
    from_box: np.ndarray | None = None
    support: np.ndarray | None = None

    @classmethod
    def from_wheels(cls, wheels: list[WheelEllipse]) -> 'FrameInput':
        """What the ellipse fitter publishes, as the tracker takes it."""
        return cls([w.ellipse for w in wheels], np.array([w.wheel for w in wheels], int),
                   np.array([w.cyclist_index for w in wheels], int),
                   np.array([w.from_box for w in wheels], bool),
                   np.array([w.support for w in wheels], float))


@dataclass
class StepResult:
    """What one tracker step produced: states of confirmed tracks and human-readable notes."""

    states: list[CyclistState]
    tracks: list[Track]
    notes: list[str]
    rejected_wheels: list[str]
    # (N, 2) base_link ground points of this frame's usable wheels (the tracker's measurements).
    wheel_points: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))


class CyclistTracker:
    """Multi-cyclist tracker over frames, living in the current base_link."""

    def __init__(self, params: TrackerParams = TrackerParams()) -> None:
        self.params = params
        self.tracks: list[Track] = []
        self.last_time: float | None = None
        self.rng = np.random.default_rng(params.filter.seed)
        self._next_id = 1

    def reset(self) -> None:
        self.tracks = []
        self.last_time = None

    def step(self, time: float, frame: FrameInput, camera: CameraModel,
             ego_speed: float | None = None, ego_yaw_rate: float = 0.0) -> StepResult:
        """Advance to time (s), apply the ego motion since the last frame, update with the frame."""
        notes: list[str] = []
        if not math.isfinite(time):
            raise ValueError(f'frame time must be finite, got {time}')
        speed = self.params.default_ego_speed if ego_speed is None else ego_speed
        if self.last_time is not None:
            dt = time - self.last_time
            if dt < 0:
                notes.append(f'time went backwards by {-dt:.3f} s: tracks reset')
                self.reset()
            elif dt > self.params.max_dt:
                notes.append(f'{dt:.2f} s since the last frame (> max_dt {self.params.max_dt} s): '
                             'tracks reset')
                self.reset()
        dt = 0.0 if self.last_time is None else time - self.last_time
        if dt > 0:
            dx, dy, dyaw = ego_displacement(speed, ego_yaw_rate, dt)
            for track in self.tracks:
                track.filter.apply_ego_motion(dx, dy, dyaw)
                track.ego_yaw += dyaw
                track.filter.predict(dt)
        self.last_time = time

        wheels = wheels_on_ground(frame.ellipses, camera, self.params.geometry, frame.from_box,
                                  frame.support)
        rejected = [f'ellipse {i}: {r}' for i, r in enumerate(wheels.reason) if r]
        measurements = pair_wheels(wheels, frame.labels, frame.groups, self.params.pairing)
        if frame.support is not None:  # fitted ellipses, which can be wrong
            measurements = [replace(m, outlier_prob=self.params.filter.particle_outlier_prob)
                            for m in measurements]

        cost = np.full((len(self.tracks), len(measurements)), np.inf)
        for r, track in enumerate(self.tracks):
            for c, meas in enumerate(measurements):
                y, s = track.filter.innovation(meas)
                d2, det = mahalanobis_2x2(*y.tolist(), s)
                if det == 0.0:
                    continue  # singular
                cost[r, c] = d2 + math.log(max(det, 1e-12))
                if d2 > self.params.gate_chi2:
                    cost[r, c] = np.inf
        matches, lost, new = associate(cost, math.inf)  # gated above: barred cells are inf
        for r, c in matches:
            self.tracks[r].filter.update(measurements[c])
            self.tracks[r].life.record(True, time)
            self.tracks[r].n_wheels = measurements[c].n_wheels
            self.tracks[r].record_speed(time)
            self.tracks[r].record_lean(time, measurements[c],
                                       self.params.filter.min_speed_for_heading)
        for r in lost:
            self.tracks[r].life.record(False, time)
        self.tracks = [t for t in self.tracks if not t.life.dead(time)]
        for c in new:
            life = TrackLife(self.params.life, last_update_time=time)
            life.record(True, time)
            self.tracks.append(Track(id=f'cyclist_{self._next_id}',
                                     filter=make_filter(measurements[c], self.params.filter,
                                                        self.rng),
                                     life=life, n_wheels=measurements[c].n_wheels))
            self._next_id += 1
        states = [self.state_of(t) for t in self.tracks if t.confirmed]
        return StepResult(states=states, tracks=[t for t in self.tracks if t.confirmed],
                          notes=notes, rejected_wheels=rejected,
                          wheel_points=wheels.xy[wheels.valid].reshape(-1, 2))

    @staticmethod
    def state_of(track: Track) -> CyclistState:
        mean, cov = track.filter.mean_cov()
        hits = sum(track.life.history) / max(len(track.life.history), 1)
        confidence = hits * (1.0 if track.n_wheels >= 2 else 0.6)
        return CyclistState(id=track.id, x=float(mean[0]), y=float(mean[1]), vx=float(mean[2]),
                            vy=float(mean[3]), heading=float(track.filter.heading()),
                            speed=float(math.hypot(mean[2], mean[3])), covariance=cov,
                            confidence=float(confidence))
