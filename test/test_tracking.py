"""Tracking: the three filters on exact projected wheels with noise, ego motion, bad time."""
import math

import numpy as np
import pytest

from collision_sim import crossing_collision, straight_scene
from cyclist_state_ros.core.types import Ellipse
from cyclist_state_ros.core.tracking import (FilterParams, CyclistTracker, FrameInput,
                                             TrackerParams, ego_displacement)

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


def test_turn_rate_is_the_heading_slope_across_the_wrap():
    from cyclist_state_ros.core.tracking import Track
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
        before = filt.p[:, 4].copy()
        for _ in range(10):
            filt.predict(0.1)
        return float(np.std(filt.p[:, 4] - before))

    quiet = omega_std(particle_turn_accel_sigma=0.01, turn_accel_sigma=2.0)
    lively = omega_std(particle_turn_accel_sigma=0.3, turn_accel_sigma=0.01)
    assert quiet == pytest.approx(0.01, rel=0.2)  # sigma * sqrt(1 s)
    assert lively == pytest.approx(0.3, rel=0.2)
