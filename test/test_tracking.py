"""Tracking: the three filters on exact projected wheels with noise, ego motion, bad time."""
from collections import deque
import math

import numpy as np
import pytest

from collision_sim import crossing_collision, straight_scene
from cyclist_state_ros.core.types import Ellipse
from cyclist_state_ros.core.tracking import (FilterParams, CyclistTracker, FrameInput,
                                             LeanTurn, TrackerParams, ct_step, ego_displacement)

FILTERS = ('kalman', 'kalman_ct', 'particle')


def run(scene, filter_name):
    tracker = CyclistTracker(TrackerParams(filter=FilterParams(filter=filter_name)))
    out = []
    for f in scene.frames:
        step = tracker.step(f.time, f.frame, scene.camera, scene.ego_speed, scene.ego_yaw_rate)
        out.append((f, step))
    return tracker, out


@pytest.mark.parametrize('filter_name', FILTERS)
def test_crossing_cyclist_state_converges(filter_name):
    scene = straight_scene((22.0, -8.0), math.pi / 2, 4.0, ego_speed=6.0, duration=3.0,
                           noise_px=1.0, seed=3)
    _, out = run(scene, filter_name)
    late = [(f, s) for f, s in out if f.time >= 1.5 and s.states]
    assert len(late) >= 10
    ids = {s.states[0].id for _, s in late}
    assert len(ids) == 1  # one stable id
    pos = np.median([math.hypot(s.states[0].x - f.truth_xy[0], s.states[0].y - f.truth_xy[1])
                     for f, s in late])
    vel = np.median([math.hypot(s.states[0].vx - f.truth_velocity[0],
                                s.states[0].vy - f.truth_velocity[1]) for f, s in late])
    heading = np.median([abs(math.remainder(s.states[0].heading - f.truth_heading, 2 * math.pi))
                         for f, s in late])
    assert pos < 0.4 and vel < 0.8 and math.degrees(heading) < 12


@pytest.mark.parametrize('filter_name', FILTERS)
def test_turning_ego_is_compensated(filter_name):
    """A cyclist standing still in the world, the ego on a left curve: velocity stays ~0."""
    scene = straight_scene((18.0, 3.0), 0.0, 0.0, ego_speed=8.0, ego_yaw_rate=0.2,
                           duration=2.0, noise_px=0.5, seed=1)
    _, out = run(scene, filter_name)
    last_f, last = out[-1]
    assert last.states
    s = last.states[0]
    assert math.hypot(s.x - last_f.truth_xy[0], s.y - last_f.truth_xy[1]) < 0.4
    assert math.hypot(s.vx, s.vy) < 0.8


def test_no_odometry_uses_the_configured_speed():
    scene = straight_scene((20.0, 3.0), 0.0, 0.0, ego_speed=5.0, duration=2.0, noise_px=0.5)
    tracker = CyclistTracker(TrackerParams(default_ego_speed=5.0))
    for f in scene.frames:
        step = tracker.step(f.time, f.frame, scene.camera, None, 0.0)
    assert step.states and math.hypot(step.states[0].vx, step.states[0].vy) < 0.6


def test_time_backwards_resets_with_a_note():
    scene = crossing_collision(noise_px=0.5)
    tracker = CyclistTracker()
    for f in scene.frames[:26]:
        tracker.step(f.time, f.frame, scene.camera, 8.0, 0.0)
    assert any(t.confirmed for t in tracker.tracks)
    step = tracker.step(f.time - 1.0, f.frame, scene.camera, 8.0, 0.0)
    assert any('backwards' in n for n in step.notes)
    assert step.states == [] and all(not t.confirmed for t in tracker.tracks)


def test_bad_and_single_wheels_do_not_break_tracking():
    scene = straight_scene((15.0, -4.0), math.pi / 2, 3.0, ego_speed=5.0, duration=2.0,
                           noise_px=0.5)
    tracker = CyclistTracker()
    bad = FrameInput([], np.zeros(0, int))
    for k, f in enumerate(scene.frames):
        frame = f.frame
        if k % 4 == 1:  # only the front wheel
            frame = FrameInput(frame.ellipses[:1], frame.labels[:1])
        if k % 4 == 2:  # a NaN ellipse beside the real ones
                frame = FrameInput(frame.ellipses + [Ellipse(math.nan, 1.0, 5.0, 3.0, 0.0)],
                               np.append(frame.labels, 0))
        if k == 11:
            frame = bad  # an empty array
        step = tracker.step(f.time, frame, scene.camera, 5.0, 0.0)
        # The usable wheels' ground points, near the cyclist (the wheels are +-0.5 m from it).
        assert step.wheel_points.shape == (len(frame.ellipses) - len(step.rejected_wheels), 2)
        assert np.all(np.linalg.norm(step.wheel_points - f.truth_xy, axis=1) < 1.0)
        if k % 4 == 2:
            assert any('non-finite' in r for r in step.rejected_wheels)
    assert len(step.states) == 1
    s = step.states[0]
    assert math.hypot(s.x - scene.frames[-1].truth_xy[0], s.y - scene.frames[-1].truth_xy[1]) < 0.5


def test_non_finite_time_is_an_error():
    with pytest.raises(ValueError, match='finite'):
        CyclistTracker().step(math.nan, FrameInput([]), crossing_collision().camera)


def test_ego_displacement_arc():
    dx, dy, dyaw = ego_displacement(10.0, 0.5, 1.0)
    r = 20.0
    assert dyaw == pytest.approx(0.5)
    assert dx == pytest.approx(r * math.sin(0.5)) and dy == pytest.approx(r * (1 - math.cos(0.5)))
    assert ego_displacement(10.0, 0.0, 0.1) == pytest.approx((1.0, 0.0, 0.0))


def test_unknown_filter_is_rejected():
    with pytest.raises(ValueError, match='filter must be one of'):
        FilterParams(filter='lstm')


def test_systematic_resampling_matches_filterpy():
    from filterpy.monte_carlo import systematic_resample as filterpy_resample
    from cyclist_state_ros.core.tracking import systematic_resample

    class SameOffset:  # hands our function the offset filterpy draws from numpy's global RNG
        def random(self):
            return np.random.random()

    w = np.random.default_rng(0).random(500)
    w /= w.sum()
    np.random.seed(5)
    expected = filterpy_resample(w)
    np.random.seed(5)
    assert np.array_equal(systematic_resample(w, SameOffset()), expected)


def test_systematic_resampling_copies_each_particle_floor_or_ceil_of_n_times_its_weight():
    from cyclist_state_ros.core.tracking import systematic_resample
    rng = np.random.default_rng(3)
    for n, power in ((1, 1.0), (7, 1.0), (2000, 1.0), (2000, 30.0), (3, 200.0)):
        w = rng.random(n) ** power
        w /= w.sum()
        idx = systematic_resample(w, rng)
        assert len(idx) == n and np.all(np.diff(idx) >= 0)
        counts = np.bincount(idx, minlength=n)
        assert np.all(np.abs(counts - n * w) < 1.0 + 1e-9)


def test_single_precision_trig_is_within_1e_6_and_float64():
    from cyclist_state_ros.core.tracking import cos_sin_single
    angle = np.random.default_rng(0).uniform(-10.0, 10.0, 100000)
    cos, sin = cos_sin_single(angle)
    assert cos.dtype == sin.dtype == np.float64
    assert np.abs(cos - np.cos(angle)).max() < 1e-6 and np.abs(sin - np.sin(angle)).max() < 1e-6


def test_turn_rate_is_the_heading_slope_across_the_wrap():
    from cyclist_state_ros.core.tracking import Track
    from cyclist_state_ros.core.wheel_geometry import wrap_angle
    track = Track(id='t', filter=None, life=None)
    for k in range(8):  # 0.5 rad/s through +-pi
        track.heading_history.append((0.1 * k, math.remainder(3.0 + 0.05 * k, 2 * math.pi)))
    rate, sigma = track.turn_rate(8)
    assert rate == pytest.approx(0.5, abs=1e-6) and sigma < 0.05
    assert Track(id='u', filter=None, life=None).turn_rate(8) == (0.0, math.inf)


def test_particle_turn_noise_is_its_own_parameter():
    """The particle filter's turn-rate spread follows particle_turn_accel_sigma, not the UKF's
    turn_accel_sigma (a larger one there made the CT Kalman turn riders beside the car into it)."""
    import copy
    import dataclasses
    scene = straight_scene((15.0, -5.0), math.pi / 2, 4.0, 5.0, duration=1.0)
    tracker, _ = run(scene, 'particle')
    base = tracker.tracks[0].filter

    def omega_std(**changes) -> float:
        filt = copy.deepcopy(base)
        filt.params = dataclasses.replace(filt.params, **changes)
        filt.rng = np.random.default_rng(3)
        before = filt.p[4].copy()
        for _ in range(10):
            filt.predict(0.1)
        return float(np.std(filt.p[4] - before))

    quiet = omega_std(particle_turn_accel_sigma=0.01, turn_accel_sigma=2.0)
    lively = omega_std(particle_turn_accel_sigma=0.3, turn_accel_sigma=0.01)
    assert quiet == pytest.approx(0.01, rel=0.2)  # sigma * sqrt(1 s)
    assert lively == pytest.approx(0.3, rel=0.2)


def _position_measurement(xy, sigma=0.05, heading=math.nan, heading_sigma=math.inf):
    from cyclist_state_ros.core.cyclist_association import CyclistMeasurement
    return CyclistMeasurement(
        xy=np.asarray(xy, dtype=float), cov=sigma ** 2 * np.eye(2), heading=heading,
        heading_sigma=heading_sigma, heading_mod_pi=False, candidates=np.zeros(0),
        candidate_sigma=math.inf, wheel_bearing=np.zeros(2), wheel_ratio=np.ones(2),
        wheel_ratio_sigma=np.full(2, 0.1), wheel_cos_elevation=np.ones(2), wheel_indices=(0, 1))


def _ride(params, omega, seconds=3.0, speed=4.0, sigma=0.05, seed=0):
    """A ConstantVelocityKalman fed positions of a rider turning at omega (rad/s) from (10, 0)
    heading +x; returns the filter and its (velocity error, steady-model weight) per step."""
    from cyclist_state_ros.core.tracking import ConstantVelocityKalman
    rng = np.random.default_rng(seed)
    filt = ConstantVelocityKalman(_position_measurement((10.0, 0.0), sigma), params)
    out = []
    x, y, h, dt = 10.0, 0.0, 0.0, 0.1
    for _ in range(int(round(seconds / dt))):
        h += omega * dt
        x += speed * dt * math.cos(h)
        y += speed * dt * math.sin(h)
        filt.predict(dt)
        filt.update(_position_measurement(np.array([x, y]) + rng.normal(0, sigma, 2), sigma))
        v_true = speed * np.array([math.cos(h), math.sin(h)])
        out.append((float(np.linalg.norm(filt.mean_cov()[0][2:] - v_true)), float(filt.mu[0])))
    return filt, out


def test_imm_weights_the_steady_model_for_a_steady_rider_and_the_manoeuvring_one_in_a_turn():
    params = FilterParams(heading_update=False)
    filt, steady = _ride(params, omega=0.0)
    assert len(filt.models) == 2
    assert np.mean([mu for _, mu in steady[-10:]]) > 0.6
    assert steady[-1][0] < 0.3
    _, turning = _ride(params, omega=0.8)  # 3.2 m/s^2 lateral: a tight turn
    assert np.mean([mu for _, mu in turning[-10:]]) < 0.4
    # The mixture follows the turn much better than its steady model would on its own.
    one_steady = FilterParams(heading_update=False, manoeuvre_accel_sigma=0.0,
                              accel_sigma=params.steady_accel_sigma)
    filt1, alone = _ride(one_steady, omega=0.8)
    assert len(filt1.models) == 1
    assert np.median([e for e, _ in turning[10:]]) < 0.5 * np.median([e for e, _ in alone[10:]])


def _brake_ride(params, decel, seconds=4.0, brake_at=2.0, speed=4.0, sigma=0.05, seed=0):
    """A CoordinatedTurnParticle fed positions of a rider along +x who brakes at decel (m/s^2)
    from brake_at on; returns (time, speed error, weighted manoeuvring share) per step."""
    from cyclist_state_ros.core.tracking import CoordinatedTurnParticle
    rng = np.random.default_rng(seed)
    filt = CoordinatedTurnParticle(_position_measurement((10.0, 0.0), sigma), params,
                                   np.random.default_rng(seed + 1))
    x, v, dt, out = 10.0, speed, 0.1, []
    for k in range(int(round(seconds / dt))):
        t = (k + 1) * dt
        a = -decel if t > brake_at else 0.0
        x += v * dt + 0.5 * a * dt * dt
        v = max(v + a * dt, 0.0)
        filt.predict(dt)
        filt.update(_position_measurement((x + rng.normal(0, sigma), rng.normal(0, sigma)),
                                          sigma))
        mean, _ = filt.mean_cov()
        out.append((t, abs(math.hypot(*mean[2:]) - v), float(filt.w @ filt.manoeuvring)))
    return out


def test_particle_modes_follow_a_steady_rider_smoothly_and_a_braking_one_quickly():
    """The particles' jump-Markov modes: the steady mode's particles win while the rider
    rides on, the manoeuvring ones when it brakes; each beats one speed noise for both."""
    def late(rows):  # 0.5-1.5 s after braking began
        rows = [r for r in rows if 2.5 < r[0] <= 3.5]
        return float(np.median([r[1] for r in rows])), float(np.mean([r[2] for r in rows]))

    modes = FilterParams(filter='particle', heading_update=False)
    steady_err, steady_share = late(_brake_ride(modes, 0.0))
    brake_err, brake_share = late(_brake_ride(modes, 2.0))
    assert steady_share < 0.4 < 0.6 < brake_share
    one_quick = FilterParams(filter='particle', heading_update=False, manoeuvre_accel_sigma=0.0,
                             accel_sigma=0.5)
    one_steady = FilterParams(filter='particle', heading_update=False,
                              manoeuvre_accel_sigma=0.0, accel_sigma=modes.steady_accel_sigma)
    assert late(_brake_ride(one_quick, 2.0))[1] == 0.0  # one model: no mode flips
    assert steady_err < late(_brake_ride(one_quick, 0.0))[0]
    assert brake_err < 0.6 * late(_brake_ride(one_steady, 2.0))[0]


def test_imm_mixture_covariance_holds_the_spread_between_the_models():
    filt, _ = _ride(FilterParams(heading_update=False), omega=0.8, seconds=1.0)
    x, p = filt.mean_cov()
    xs = np.array([m.x for m in filt.models])
    assert np.allclose(x, filt.mu @ xs)
    for m in filt.models:  # each model's own covariance is no larger than the mixture's
        assert np.all(np.linalg.eigvalsh(p - filt.mu.max() * m.P) > -1e-9)


def test_new_track_velocity_prior_lies_along_a_measured_heading():
    from cyclist_state_ros.core.tracking import velocity_prior
    params = FilterParams()
    iso = velocity_prior(_position_measurement((10.0, 0.0)), params)
    assert np.allclose(iso, params.init_speed_sigma ** 2 * np.eye(2))
    vague = velocity_prior(_position_measurement((10.0, 0.0), heading=0.3, heading_sigma=1.0),
                           params)
    assert np.allclose(vague, iso)
    sharp = velocity_prior(_position_measurement((10.0, 0.0), heading=math.pi / 2,
                                                 heading_sigma=0.02), params)
    evals, evecs = np.linalg.eigh(sharp)
    assert evals[1] == pytest.approx(params.init_speed_sigma ** 2)
    assert abs(evecs[1, 1]) == pytest.approx(1.0)  # the wide axis is the heading (+y)
    across = params.init_speed_sigma * math.sin(math.hypot(0.02, params.heading_weave_sigma))
    assert evals[0] == pytest.approx(max(across, params.init_across_speed_sigma) ** 2)


def test_rider_weave_widens_the_heading_measurement():
    """The same heading measurement 0.05 rad off the motion turns the velocity less when the
    frame's heading is known to swing about the motion (heading_weave_sigma)."""
    from cyclist_state_ros.core.tracking import ConstantVelocityKalman

    def turned(weave: float) -> float:
        params = FilterParams(heading_weave_sigma=weave, manoeuvre_accel_sigma=0.0)
        filt = ConstantVelocityKalman(_position_measurement((10.0, 0.0)), params)
        for k in range(1, 11):  # settle at 4 m/s along +x
            filt.predict(0.1)
            filt.update(_position_measurement((10.0 + 0.4 * k, 0.0)))
        before = filt.heading()
        filt.predict(0.1)
        filt.update(_position_measurement((14.4, 0.0), heading=0.05, heading_sigma=0.02))
        return filt.heading() - before

    assert 0 < turned(0.3) < 0.5 * turned(0.0)


def test_imm_parameters_are_checked():
    with pytest.raises(ValueError, match='manoeuvre_switch_prob'):
        FilterParams(manoeuvre_switch_prob=0.0)
    with pytest.raises(ValueError, match='steady_accel_sigma'):
        FilterParams(steady_accel_sigma=0.0)
    with pytest.raises(ValueError, match=r'must be 0 \(one model\) or > steady'):
        FilterParams(steady_accel_sigma=0.5, manoeuvre_accel_sigma=0.3)
    FilterParams(steady_accel_sigma=0.5, manoeuvre_accel_sigma=0.0)  # one model: fine


def test_turn_rate_is_measured_on_the_responsive_model():
    """In a turn the manoeuvring model's heading lags the truth less than the mixture's, and
    that is the heading a track's turn rate is fitted to."""
    params = FilterParams(heading_update=False)
    filt, _ = _ride(params, omega=0.6, seconds=1.0)
    truth = 0.6 * 1.0
    assert abs(filt.responsive_heading() - truth) < abs(filt.heading() - truth)
    from cyclist_state_ros.core.cyclist_association import TrackLife, TrackLifeParams
    from cyclist_state_ros.core.tracking import Track
    from cyclist_state_ros.core.wheel_geometry import wrap_angle
    track = Track(id='t', filter=filt, life=TrackLife(TrackLifeParams()), updates=10)
    track.record_speed(1.0)
    assert track.heading_history[-1][1] == pytest.approx(filt.responsive_heading())


def test_imm_weights_its_models_by_the_measured_heading_too():
    """The same positions with a frame heading turned away from the motion move weight to the
    manoeuvring model (with the positions alone the two runs would weigh the models alike)."""
    from cyclist_state_ros.core.tracking import ConstantVelocityKalman

    def steady_weight(last_heading: float) -> float:
        # A small weave std, so that a 0.25 rad frame turn is well beyond it.
        filt = ConstantVelocityKalman(_position_measurement((10.0, 0.0)),
                                      FilterParams(heading_weave_sigma=0.1))
        for k in range(1, 21):  # 2 s steady at 4 m/s along +x
            filt.predict(0.1)
            filt.update(_position_measurement((10.0 + 0.4 * k, 0.0), heading=0.0,
                                              heading_sigma=0.1))
        assert filt.mu[0] > 0.6
        filt.predict(0.1)
        filt.update(_position_measurement((18.4, 0.0), heading=last_heading, heading_sigma=0.1))
        return float(filt.mu[0])

    assert steady_weight(0.25) < steady_weight(0.0) - 0.005


def _ratio_measurement(bearing: float, deltas, delta_sigma: float):
    """A two-wheel measurement whose only heading cue is each wheel's axis ratio (delta)."""
    meas = _position_measurement((20.0, -2.5))
    meas.wheel_bearing = np.full(len(deltas), bearing)
    meas.wheel_delta = np.asarray(deltas, dtype=float)
    meas.wheel_delta_sigma = np.full(len(deltas), delta_sigma)
    return meas


def test_axis_ratio_heading_is_the_candidate_the_track_heading_picks():
    from cyclist_state_ros.core.tracking import axis_ratio_heading
    bearing, heading = -0.12, 0.05  # a rider ahead on the right, nearly edge-on, turning left
    meas = _ratio_measurement(bearing, [heading - bearing, heading - bearing + 0.01], 0.01)
    picked = axis_ratio_heading(meas, reference=0.0, reference_sigma=0.03)
    assert picked is not None
    assert picked[0] == pytest.approx(heading + 0.005, abs=1e-6)
    assert picked[1] == pytest.approx(0.01 / math.sqrt(2), rel=1e-6)  # two wheels fused
    # An uncertain track heading cannot tell bearing + delta from bearing - delta: no pick.
    assert axis_ratio_heading(meas, reference=0.0, reference_sigma=0.3) is None
    # A measurement without axis-ratio cues gives none either.
    assert axis_ratio_heading(_position_measurement((20.0, -2.5)), 0.0, 0.03) is None


def test_axis_ratio_heading_beats_the_pair_vector_for_an_edge_on_rider():
    """A rider 35 m ahead, nearly edge-on, unlabelled wheels: the rear->front vector is mostly
    range noise, the axis ratios (resolved by a reference heading) measure the heading well."""
    from cyclist_state_ros.core.cyclist_association import pair_wheels
    from cyclist_state_ros.core.tracking import axis_ratio_heading
    from cyclist_state_ros.core.wheel_geometry import wheels_on_ground
    heading = 0.15
    scene = straight_scene((35.0, -3.0), heading, 4.0, ego_speed=4.0, duration=2.0,
                           noise_px=1.0, seed=4, labels=False)
    pair_errors, ratio_errors = [], []
    for f in scene.frames:
        meas = pair_wheels(wheels_on_ground(f.frame.ellipses, scene.camera))
        assert len(meas) == 1 and meas[0].n_wheels == 2
        m = meas[0]
        pair_errors.append(abs(math.remainder(2 * (m.heading - heading), 2 * math.pi)) / 2)
        picked = axis_ratio_heading(m, heading + 0.03, 0.03)  # a track heading 2 deg off
        if picked is not None:
            ratio_errors.append(abs(picked[0] - heading))
    assert len(ratio_errors) >= 0.8 * len(pair_errors)
    assert np.median(ratio_errors) < 0.5 * np.median(pair_errors)


def test_robust_likelihood_is_normalised_for_every_sigma():
    """Particles weighed with different stds: the Gaussian part must integrate to the same mass,
    or a broad (uninformative) prediction would score as well as a sharp one."""
    from cyclist_state_ros.core.tracking import robust_likelihood
    residual = np.linspace(-5.0, 5.0, 200001)
    step = residual[1] - residual[0]
    masses = [float(np.sum(robust_likelihood(residual, s) - 0.1) * step)
              for s in (0.02, 0.2)]
    assert masses == pytest.approx([0.9 * math.sqrt(2 * math.pi)] * 2, rel=1e-3)


def test_kalman_takes_the_axis_ratio_heading_its_motion_resolves():
    from cyclist_state_ros.core.tracking import ConstantVelocityKalman
    heading, bearing = 0.05, -0.12

    def last_heading(axis_ratio: bool) -> float:
        params = FilterParams(axis_ratio_heading_update=axis_ratio, manoeuvre_accel_sigma=0.0)
        filt = ConstantVelocityKalman(_position_measurement((20.0, -2.5)), params)
        for k in range(1, 31):  # 3 s at 4 m/s along heading 0.05
            filt.predict(0.1)
            d = 0.4 * k
            filt.update(_position_measurement((20.0 + d * math.cos(heading),
                                               -2.5 + d * math.sin(heading))))
        filt.predict(0.1)
        meas = _ratio_measurement(bearing, [heading + 0.04 - bearing] * 2, 0.01)
        meas.xy = np.array([20.0 + 12.4 * math.cos(heading), -2.5 + 12.4 * math.sin(heading)])
        filt.update(meas)
        return filt.last_heading

    assert last_heading(True) == pytest.approx(heading + 0.04, abs=1e-6)
    # Without it the position-only measurement leaves the motion's own heading.
    assert abs(last_heading(False) - (heading + 0.04)) > 0.02


def _track_with_leans(omegas, sigma=0.05):
    """A confirmed track whose lean history holds these yaw rates, one per 0.1 s frame."""
    from cyclist_state_ros.core.cyclist_association import TrackLife, TrackLifeParams
    from cyclist_state_ros.core.tracking import Track
    from cyclist_state_ros.core.wheel_geometry import wrap_angle
    life = TrackLife(TrackLifeParams())
    track = Track(id='cyclist_1', filter=None, life=life)
    for k, w in enumerate(omegas):
        track.lean_history.append((0.1 * k, float(w), sigma))
    life.last_update_time = 0.1 * (len(omegas) - 1)
    return track


def test_lean_turn_rate_tells_a_turn_from_a_weave():
    rng = np.random.default_rng(0)
    straight = rng.normal(0.0, 0.05, 20)
    turn = _track_with_leans(np.concatenate([straight, np.full(6, 0.35)]))
    lean = turn.lean_turn_rate(window=2, weave_window=20)
    assert lean.omega == pytest.approx(0.35)
    assert lean.sigma == pytest.approx(0.05 / math.sqrt(2))
    # The turn's own frames are not the weave: it is measured before the turn began.
    assert lean.weave < 0.05 and lean.weave_frames >= 18  # a noise sample may join the run
    # A weaving rider at the top of a swing: the swings before it are its weave.
    t = 0.1 * np.arange(26)
    weave = _track_with_leans(0.5 * np.sin(2 * math.pi * t / 2.0 + 1.0))
    swing = weave.lean_turn_rate(window=2, weave_window=20)
    assert abs(swing.omega) > 0.3 and swing.weave > 0.25


def test_a_lean_outlives_updates_without_one_by_at_most_max_age():
    """An update that shows no lean (a detection box's inscribed ellipse has no tilt) leaves the
    last leans standing for max_age_s after them; later, or with 0, there is no lean."""
    turn = _track_with_leans(np.concatenate([np.zeros(10), np.full(4, 0.35)]))
    assert turn.lean_turn_rate(max_age_s=0.0).omega == pytest.approx(0.35)
    turn.life.last_update_time += 0.1  # one update without a lean
    assert turn.lean_turn_rate(max_age_s=0.0) == LeanTurn()
    kept = turn.lean_turn_rate(max_age_s=0.25)
    assert kept.omega == pytest.approx(0.35) and kept.weave_frames >= 8
    turn.life.last_update_time += 0.2  # 0.3 s since the last lean
    assert turn.lean_turn_rate(max_age_s=0.25) == LeanTurn()


def test_lean_swing_is_the_heading_change_of_the_run_and_of_the_weaves_largest():
    """swing: the current run of leans to one side integrated over time (rad); weave_swing: the
    largest such run before it, where a weave's alternate and a steady ride's are noise."""
    rng = np.random.default_rng(1)
    turn = _track_with_leans(np.concatenate([rng.normal(0.0, 0.05, 20), np.full(6, 0.35)]))
    lean = turn.lean_turn_rate(window=2, weave_window=20)
    assert 0.21 - 1e-9 <= lean.swing <= 0.21 + 0.02  # 6 frames x 0.1 s x 0.35 rad/s (+ noise)
    assert lean.weave_swing < 0.03
    # A weave at the top of a swing: half a swing so far, its earlier full swings larger.
    t = 0.1 * np.arange(36)
    weave = _track_with_leans(0.5 * np.cos(math.pi * (t - t[-1])))  # period 2 s, at its top
    swing = weave.lean_turn_rate(window=2, weave_window=20)
    full = 0.5 * 2 / math.pi * 1.0  # a half period's integral of the yaw rate
    assert swing.weave_swing == pytest.approx(full, rel=0.15)
    assert abs(swing.swing) < 0.75 * swing.weave_swing
    # Frames missed in between count by their time, up to 0.3 s a gap.
    gappy = _track_with_leans(np.full(4, 0.3))
    gappy.lean_history = deque([(tk, w, s_) for tk, (_, w, s_) in
                                zip([0.0, 0.1, 0.4, 1.4], gappy.lean_history)],
                               maxlen=gappy.lean_history.maxlen)
    gappy.life.last_update_time = 1.4
    assert gappy.lean_turn_rate().swing == pytest.approx(0.3 * (0.1 + 0.1 + 0.3 + 0.3))


def test_the_weaves_swing_is_its_runs_the_other_way_seen_whole():
    """A weak frame in a turn splits its run, but the part before is not taken for the weave
    (same sign); a swing the other way cut off by the start of the history counts twice what
    was seen of it (it began before), a whole one as it is."""
    rng = np.random.default_rng(2)
    omegas = np.concatenate([rng.normal(0.0, 0.05, 20), np.full(10, 0.35)])
    turn = _track_with_leans(omegas)
    turn.lean_history[25] = (2.5, 0.02, 0.5)  # one frame's lean hardly seen
    lean = turn.lean_turn_rate(window=2, weave_window=20)
    assert lean.swing == pytest.approx(4 * 0.1 * 0.35)
    assert lean.weave_swing < 0.03  # the noise's runs the other way, not the turn's first part
    cut = _track_with_leans(np.concatenate([np.full(4, -0.4), np.full(4, 0.4)]))
    assert cut.lean_turn_rate(window=2, weave_window=20).weave_swing == \
        pytest.approx(2 * 4 * 0.1 * 0.4)
    whole = _track_with_leans(np.concatenate([[0.0, 0.0], np.full(4, -0.4), np.full(4, 0.4)]))
    assert whole.lean_turn_rate(window=2, weave_window=20).weave_swing == \
        pytest.approx(4 * 0.1 * 0.4)


def test_lean_turn_rate_needs_a_lean_this_frame_and_history_for_the_weave():
    track = _track_with_leans(np.full(5, 0.3))
    track.life.last_update_time += 0.1  # updated since, without a lean
    assert math.isinf(track.lean_turn_rate().sigma)
    young = _track_with_leans([0.0, 0.3, 0.3])
    lean = young.lean_turn_rate(window=2)
    assert lean.omega == pytest.approx(0.3) and math.isinf(lean.weave)


@pytest.mark.parametrize('filter_name', FILTERS)
def test_lean_yaw_rate_of_a_turning_rider_seen_from_behind(filter_name):
    """The wheels' lean gives the turn rate tan(lean) g / v within a few frames of the turn."""
    from collision_sim import turning_scene
    scene = turning_scene((20.0, -2.5), 0.0, 4.0, 4.0, turn_start=2.5, turn_rate=0.4,
                          duration=3.2, noise_px=1.0, seed=3)
    tracker, out = run(scene, filter_name)
    track = tracker.tracks[0]
    omegas = [w for t, w, _ in track.lean_history]
    times = [t for t, _, _ in track.lean_history]
    before = [w for t, w in zip(times, omegas) if t < 2.45]
    after = [w for t, w in zip(times, omegas) if t > 2.75]
    assert abs(np.mean(before)) < 0.05
    assert np.mean(after) == pytest.approx(0.4, abs=0.08)


def test_lean_of_a_stopped_rider_is_not_a_yaw_rate():
    """min_speed_for_heading may be 0: a rider at standstill has no lean yaw rate (g tan / v),
    rather than a division by zero."""
    from cyclist_state_ros.core.cyclist_association import (PairingParams, TrackLife,
                                                            TrackLifeParams, pair_wheels)
    from cyclist_state_ros.core.tracking import Track
    from cyclist_state_ros.core.wheel_geometry import wrap_angle
    from cyclist_state_ros.core.wheel_geometry import wheels_on_ground
    from collision_sim import wheel_ellipse
    cam = straight_scene((20.0, -2.5), 0.0, 4.0, 4.0, duration=0.1).camera
    ellipses = [wheel_ellipse(cam, np.array([x, -2.5]), 0.0, 0.33, lean=0.2)
                for x in (20.5, 19.5)]
    wheels = wheels_on_ground(ellipses, cam)
    meas = pair_wheels(wheels, np.array([1, 2]), None, PairingParams())[0]
    assert len(meas.wheel_tilt) == 2

    class Stopped:
        def mean_cov(self):
            return np.zeros(4), np.eye(4)

        def heading(self):
            return 0.0

    track = Track(id='cyclist_1', filter=Stopped(), life=TrackLife(TrackLifeParams()),
                  updates=10)
    track.record_lean(1.0, meas, min_speed=0.0)
    assert len(track.lean_history) == 0


def test_innovation_likelihood_is_filterpys_without_scipy():
    """The IMM weighs its models by innovation_likelihood: the same number as filterpy's
    kf.likelihood, for a position update and for a one-dimensional heading update."""
    from filterpy.kalman import KalmanFilter
    from cyclist_state_ros.core.tracking import innovation_likelihood

    kf = KalmanFilter(dim_x=4, dim_z=2)
    kf.x = np.array([10.0, -2.0, 1.0, 3.0])
    kf.P = np.diag([0.3, 0.2, 1.0, 0.8])
    kf.H = np.hstack([np.eye(2), np.zeros((2, 2))])
    kf.update(np.array([10.4, -2.3]), R=np.array([[0.05, 0.01], [0.01, 0.04]]))
    assert innovation_likelihood(kf) == pytest.approx(kf.likelihood, rel=1e-9)
    h = np.array([[0.0, 0.0, -0.3, 0.1]])
    kf.update(np.array([0.7]), R=np.array([[0.02]]), H=h)
    assert innovation_likelihood(kf) == pytest.approx(kf.likelihood, rel=1e-9)
    # Far out in the tail it stays positive, as filterpy's does (the IMM divides by the sum).
    kf.update(np.array([1e4, 1e4]), R=np.eye(2) * 1e-3)
    assert innovation_likelihood(kf) > 0.0


def test_the_fitters_support_reaches_the_tracker_and_widens_its_state():
    from dataclasses import replace
    from cyclist_state_ros.core.types import WheelEllipse
    scene = straight_scene((22.0, -8.0), math.pi / 2, 4.0, ego_speed=6.0, duration=1.5,
                           noise_px=0.0, seed=3)
    first = scene.frames[0].frame
    wheels = [WheelEllipse(e, 0.3, 0.2, wheel=int(label))
              for e, label in zip(first.ellipses, first.labels)]
    frame = FrameInput.from_wheels(wheels)
    assert np.allclose(frame.support, 0.3) and not frame.from_box.any()
    assert list(frame.labels) == list(first.labels)

    def last_covariance(support):
        tracker = CyclistTracker()
        for f in scene.frames:
            step = tracker.step(f.time, replace(f.frame, support=support(f.frame)),
                                scene.camera, scene.ego_speed, scene.ego_yaw_rate)
        return step.states[0].covariance

    full = last_covariance(lambda fr: None)
    weak = last_covariance(lambda fr: np.full(len(fr.ellipses), 0.3))
    # Fits backed by 30 % of their outline (2 x 0.7 = 1.4 px against 1 px): a wider position.
    assert np.trace(weak[:2, :2]) > 1.3 * np.trace(full[:2, :2])


def test_one_wild_fitted_position_does_not_collapse_the_particle_cloud():
    """A steady rider along +x; one frame's position 2 m off across its path (a wrong fit).
    With the likelihood's floor the cloud barely moves and keeps its spread; a plain Gaussian
    (outlier_prob 0, as for ground truth's exact outlines) jumps toward it."""
    from dataclasses import replace
    from cyclist_state_ros.core.tracking import CoordinatedTurnParticle

    def after_wild(outlier_prob):
        params = FilterParams(filter='particle', heading_update=False)
        rng = np.random.default_rng(4)
        filt = CoordinatedTurnParticle(_position_measurement((10.0, 0.0), 0.1), params,
                                       np.random.default_rng(5))
        x = 10.0
        for _ in range(21):
            x += 0.4
            filt.predict(0.1)
            wild = _ == 20
            xy = (x, 2.0) if wild else (x + rng.normal(0, 0.1), rng.normal(0, 0.1))  # 20 std off
            filt.update(replace(_position_measurement(xy, 0.1), outlier_prob=outlier_prob))
        mean, cov = filt.mean_cov()
        return abs(mean[1]), math.sqrt(cov[1, 1])

    robust_offset, robust_spread = after_wild(0.05)
    plain_offset, _ = after_wild(0.0)
    assert robust_offset < 0.3 < plain_offset
    assert robust_spread > 0.01  # still a cloud, not a few copies
    with pytest.raises(ValueError, match='particle_outlier_prob'):
        FilterParams(particle_outlier_prob=1.0)


def test_only_positions_from_fitted_ellipses_may_be_outliers():
    from dataclasses import replace
    import cyclist_state_ros.core.tracking as tracking
    scene = straight_scene((22.0, -8.0), math.pi / 2, 4.0, ego_speed=6.0, duration=0.3,
                           noise_px=0.0, seed=3)
    original = tracking.CoordinatedTurnParticle.update

    def outlier_probs(support):
        """What the particle filter was told of each update's position."""
        seen = []

        def record(self, meas):
            seen.append(meas.outlier_prob)
            original(self, meas)
        tracking.CoordinatedTurnParticle.update = record
        try:
            tracker = CyclistTracker(TrackerParams(filter=FilterParams(filter='particle')))
            for f in scene.frames:
                frame = f.frame if support is None else replace(
                    f.frame, support=np.full(len(f.frame.ellipses), support))
                tracker.step(f.time, frame, scene.camera, scene.ego_speed, scene.ego_yaw_rate)
        finally:
            tracking.CoordinatedTurnParticle.update = original
        return set(seen)

    assert outlier_probs(None) == {0.0}  # ground truth's exact outlines
    assert outlier_probs(1.0) == {FilterParams().particle_outlier_prob} == {0.05}


def test_a_new_particle_cloud_spreads_its_velocities_evenly_over_the_velocity_disc():
    """Without a heading cue every velocity up to max_speed / 2 is as likely as any other:
    a quarter of the particles within half that speed (the inner disc's share of the area),
    none favoured by direction."""
    from cyclist_state_ros.core.tracking import CoordinatedTurnParticle
    params = FilterParams(filter='particle', n_particles=20000)
    filt = CoordinatedTurnParticle(_position_measurement((30.0, 2.0), 0.5), params,
                                   np.random.default_rng(0))
    speed, heading = filt.p[3], filt.p[2]
    radius = params.max_speed / 2
    assert speed.max() <= radius
    assert np.mean(speed < radius / 2) == pytest.approx(0.25, abs=0.015)
    assert np.mean(speed < radius * math.sqrt(0.5)) == pytest.approx(0.5, abs=0.015)
    velocity = speed[:, None] * np.stack([np.cos(heading), np.sin(heading)], axis=1)
    assert np.all(np.abs(velocity.mean(axis=0)) < 0.1)


def test_a_far_oncoming_riders_speed_is_not_dragged_toward_zero():
    """Canonical multi_100's third rider, 45-55 m ahead and riding toward the car at 4.34 m/s:
    its range is known to a few metres, its position across the line of sight to centimetres.
    With uniform speeds the particles that won were the slow ones (1.3 m/s after 12 updates).
    One cloud's answer depends on its draws: judged over eight. Over 40 filter seeds the median
    speeds had quartiles 3.03 / 3.41 m/s and one seed of 40 at 1.89 m/s, whose track also turned
    round a frame late (2.37 m/s the lowest with the random stream before 2026-12-24)."""
    from cyclist_state_ros.data import collision_eval_data as data
    jobs = data.synthetic_jobs(5, 100, 'canonical', 60, 10.0, 2048, 1024, 1.0, 0.3,
                               data.noise_rng(100))
    seq = next(job for job in jobs if job.name == 'multi_100')()
    medians = []
    for seed in range(8):
        tracker = CyclistTracker(TrackerParams(filter=FilterParams(filter='particle', seed=seed)))
        speeds = []
        for f in seq.frames:
            if f.time > 2.45:
                break
            step = tracker.step(f.time, f.frame, seq.camera, f.ego_speed, f.ego_yaw_rate)
            if f.time > 1.95:
                states = [tracker.state_of(t) for t in step.tracks]
                oncoming = [s for s in states if math.cos(s.heading) < -0.95 and s.x > 38.0]
                assert len(oncoming) <= 1
                speeds.extend(s.speed for s in oncoming)
        assert len(speeds) >= 4  # seen oncoming in 4 of the 5 frames at least
        medians.append(np.median(speeds))
    assert sorted(medians)[1] > 2.0  # one unlucky cloud of eight at most
    assert 3.0 < np.median(medians) < 4.34 + 0.5


def test_a_singular_position_covariance_is_an_error_not_nan_particle_weights():
    from cyclist_state_ros.core.tracking import CoordinatedTurnParticle
    filt = CoordinatedTurnParticle(_position_measurement((20.0, 0.0), 0.1),
                                   FilterParams(filter='particle'), np.random.default_rng(0))
    with pytest.raises(np.linalg.LinAlgError, match='singular position covariance'):
        filt.update(_position_measurement((20.0, 0.0), 0.0))
    assert np.all(np.isfinite(filt.w))


def test_roughening_moves_a_fast_particle_across_its_path_no_more_than_a_4_m_s_one():
    """The heading's jitter at resampling is 0.04 rad up to 4 m/s and shrinks above it, so its
    push across the path (speed x jitter) is capped: where that position is sharp a fast
    particle is not thinned out for its speed."""
    from cyclist_state_ros.core.tracking import CoordinatedTurnParticle
    params = FilterParams(filter='particle', heading_update=False, n_particles=20000)
    filt = CoordinatedTurnParticle(_position_measurement((20.0, 0.0), 0.1), params,
                                   np.random.default_rng(1))
    n = params.n_particles
    filt.p[:2] = ((20.0,), (0.0,))
    filt.p[2] = 0.0
    filt.p[3] = np.where(np.arange(n) % 3 == 0, 8.0, np.where(np.arange(n) % 3 == 1, 4.0, 2.0))
    filt.w = np.where(np.arange(n) % 5 < 2, 1.0, 1e-12)  # effective size 40 %: it resamples
    filt.w /= filt.w.sum()
    filt.update(_position_measurement((20.0, 0.0), 10.0))
    assert np.allclose(filt.w, 1.0 / n)
    jitter = {s: float(np.std(filt.p[2, np.abs(filt.p[3] - s) < 0.5])) for s in (2.0, 4.0, 8.0)}
    assert jitter[2.0] == pytest.approx(0.04, rel=0.1)
    assert jitter[4.0] == pytest.approx(0.04, rel=0.1)
    assert jitter[8.0] == pytest.approx(0.02, rel=0.1)


def test_speed_and_heading_slopes_are_least_squares_fits_through_the_wrap():
    """Track.acceleration and Track.turn_rate: the least-squares slope of the last 8 samples (as
    numpy's polyfit gives it) and its std; the heading taken the short way round at +-pi."""
    from cyclist_state_ros.core.tracking import Track
    from cyclist_state_ros.core.wheel_geometry import wrap_angle

    rng = np.random.default_rng(3)
    t = 10.0 + 0.1 * np.arange(12) + rng.uniform(-0.01, 0.01, 12)
    speed = 4.0 - 0.8 * t + rng.normal(0.0, 0.05, 12)
    track = Track(id='cyclist_1', filter=None, life=None)
    track.speed_history.extend(zip(t.tolist(), speed.tolist()))
    slope, sigma = track.acceleration(window=8)
    fit, cov = np.polyfit(t[-8:], speed[-8:], 1, cov='unscaled')
    resid = speed[-8:] - np.polyval(fit, t[-8:])
    assert slope == pytest.approx(fit[0], rel=1e-9)
    assert sigma == pytest.approx(math.sqrt(resid @ resid / 6 * cov[0, 0]), rel=1e-9)
    # A steady left turn through the heading pi: +0.5 rad/s, not a jump of -2 pi.
    heading = np.pi - 0.4 + 0.5 * (t - t[0])
    track.heading_history.extend(zip(t.tolist(), wrap_angle(heading).tolist()))
    assert np.any(np.diff(wrap_angle(heading[-8:])) < 0)  # it does cross the wrap
    rate, rate_sigma = track.turn_rate(window=8)
    assert rate == pytest.approx(0.5, abs=1e-9)
    assert rate_sigma < 0.1  # the residual floor only
    # Too few samples or too short a span: no slope.
    short = Track(id='cyclist_2', filter=None, life=None)
    short.speed_history.extend([(0.0, 1.0), (0.05, 1.1), (0.1, 1.2), (0.15, 1.3)])
    assert short.acceleration(min_span_s=0.3) == (0.0, math.inf)
    assert short.turn_rate() == (0.0, math.inf)


def test_coordinated_turn_step_lands_on_the_turning_circle_and_on_the_straight_line():
    """A turn rate w at speed v circles about the centre v / w to the left of the heading; the
    chord form must land on that circle at the angle turned, and reduce to the straight line
    (to well within float precision) as w goes to zero, without the old form's cancellation."""
    heading = np.array([0.3, -2.0, 3.0])
    speed = np.array([4.0, 1.5, 7.0])
    omega = np.array([0.5, -1.2, 0.05])
    dt = 0.7
    dx, dy, new_heading = ct_step(heading, speed, omega, dt)
    radius = speed / omega
    centre = radius * np.stack([-np.sin(heading), np.cos(heading)])
    end = centre + radius * np.stack([np.sin(new_heading), -np.cos(new_heading)])
    assert np.allclose(dx, end[0], rtol=0, atol=1e-12)
    assert np.allclose(dy, end[1], rtol=0, atol=1e-12)
    assert np.allclose(new_heading, heading + omega * dt, rtol=0, atol=0)
    # A particle cloud's step, with single-precision trig: on the same circle to a micrometre,
    # and straight where a particle does not turn.
    fx, fy, fh = ct_step(heading, speed, np.r_[omega[:2], 0.0], dt, single_precision_trig=True)
    assert np.allclose(fx[:2], end[0, :2], rtol=0, atol=1e-6)
    assert np.allclose(fy[:2], end[1, :2], rtol=0, atol=1e-6)
    assert math.hypot(fx[2] - 4.9 * math.cos(3.0), fy[2] - 4.9 * math.sin(3.0)) < 1e-6
    assert np.array_equal(fh, heading + np.r_[omega[:2], 0.0] * dt)
    for w in (0.0, 1e-9, -1e-7):
        sx, sy, sh = ct_step(0.3, 4.0, w, 0.5)
        mid = 0.3 + 0.25 * w
        assert math.hypot(sx - 2.0 * math.cos(mid), sy - 2.0 * math.sin(mid)) < 1e-14
        assert sh == 0.3 + w * 0.5
