"""Scenario outcomes: collisions happen when recorded and not before, clear cyclists stay clear."""
from __future__ import annotations

import math

import numpy as np
import pytest

from cyclist_state_ros.core.camera import tdcb_default_camera
from cyclist_state_ros.core.ego import EgoVehicle
from cyclist_state_ros.data.synth.geometry import (EgoMotion, road_to_world, world_to_base,
                                                   world_to_road)
from cyclist_state_ros.data.synth.scenarios import (CLEAR_MARGIN, COLLISION_WINDOW, SCENARIOS,
                                                    sample_scene)

CAM = tdcb_default_camera(512, 256)
EGO = EgoVehicle()


def _segment_points_in_base(motion, ego_motion: EgoMotion, t: np.ndarray, n: int = 41):
    """(T, n, 2) points along each contact-point segment, in base_link at each time."""
    rear, front = motion.contacts(t)
    s = np.linspace(0.0, 1.0, n)[None, :, None]
    pts = rear[:, None, :] + s * (front - rear)[:, None, :]
    ex, ey, eyaw = ego_motion.pose(t)
    return world_to_base(pts, ex[:, None], ey[:, None], eyaw[:, None])


def _inside(points: np.ndarray) -> np.ndarray:
    return EGO.contains(points).any(axis=-1)


@pytest.mark.parametrize('scenario', ['crossing_collision', 'turn_across'])
@pytest.mark.parametrize('seed', [0, 1, 2, 3, 4])
def test_collision_happens_at_the_recorded_time_and_not_before(scenario: str, seed: int) -> None:
    scene = sample_scene(scenario, seed, 60, 10.0, CAM)
    (cyc,) = scene.cyclists
    t_c = cyc.collision_time
    lo, hi = COLLISION_WINDOW
    assert lo * scene.duration <= t_c <= hi * scene.duration
    # Independent check: densely sampled points of the segment against EgoVehicle.contains.
    t = np.arange(0.0, t_c - 1e-4, 1e-3)
    assert not _inside(_segment_points_in_base(cyc.motion, scene.ego_motion, t)).any()
    # A real hit, not a graze: still inside 0.1 s later.
    after = np.array([t_c + 0.005, t_c + 0.02, t_c + 0.1])
    assert _inside(_segment_points_in_base(cyc.motion, scene.ego_motion, after, 401)).all()


@pytest.mark.parametrize('scenario', ['crossing_clear', 'same_direction', 'oncoming',
                                      'kerb_stop'])
@pytest.mark.parametrize('seed', [0, 1, 2, 3])
def test_clear_cyclists_keep_their_margin(scenario: str, seed: int) -> None:
    scene = sample_scene(scenario, seed, 60, 10.0, CAM)
    (cyc,) = scene.cyclists
    assert cyc.collision_time is None
    t = np.arange(0.0, scene.duration, 0.005)
    pts = _segment_points_in_base(cyc.motion, scene.ego_motion, t)
    assert EGO.distance(pts).min() >= CLEAR_MARGIN - 1e-6


def test_multi_mixes_cyclists_each_with_its_own_outcome() -> None:
    for seed in range(4):
        scene = sample_scene('multi', seed, 60, 10.0, CAM)
        assert len(scene.cyclists) >= 2
        assert len({c.trackid for c in scene.cyclists}) == len(scene.cyclists)
        t = np.arange(0.0, scene.duration, 0.005)
        for cyc in scene.cyclists:
            pts = _segment_points_in_base(cyc.motion, scene.ego_motion, t)
            if cyc.collision_time is None:
                assert EGO.distance(pts).min() >= CLEAR_MARGIN - 1e-6
            else:
                assert not _inside(pts[t < cyc.collision_time - 1e-3]).any()
                soon_after = (t > cyc.collision_time + 1e-3) & (t < cyc.collision_time + 0.1)
                assert _inside(pts[soon_after]).all()


def test_kerb_stop_cyclist_stops_and_turn_across_turns() -> None:
    scene = sample_scene('kerb_stop', 7, 60, 10.0, CAM)
    speed = scene.cyclists[0].motion.state(scene.times)['speed']
    assert speed[0] > 1.5 and speed[-1] == 0.0
    scene = sample_scene('turn_across', 7, 60, 10.0, CAM)
    heading = scene.cyclists[0].motion.state(np.array([0.0, scene.duration]))['heading']
    turned = abs(math.remainder(heading[1] - heading[0], 2 * math.pi))
    assert turned > math.radians(45)


def test_ego_yaw_rate_curves_the_road_and_the_ego_stays_in_lane() -> None:
    scene = sample_scene('same_direction', 3, 40, 10.0, CAM, ego_speed=10.0, ego_yaw_rate=0.1)
    assert scene.ego_motion.yaw_rate == 0.1 and scene.road.curvature == pytest.approx(0.01)
    x, y, yaw = scene.ego_motion.pose(scene.times)
    s, d = world_to_road(x, y, scene.road.curvature)
    assert np.allclose(d, 0.0, atol=1e-9) and np.allclose(s, 10.0 * scene.times)
    assert np.allclose(yaw, 0.1 * scene.times)
    xb, yb = road_to_world(np.array([20.0]), np.array([3.0]), 0.01)
    sb, db = world_to_road(xb, yb, 0.01)
    assert sb[0] == pytest.approx(20.0) and db[0] == pytest.approx(3.0)
    # A point ahead-left in road coordinates is ahead-left of the car in base_link too.
    base = world_to_base(np.stack([xb, yb], -1), x[:1], y[:1], yaw[:1])
    assert base[0, 0] > 0 and base[0, 1] > 0


def test_scenes_are_deterministic_per_seed() -> None:
    for scenario in SCENARIOS:
        a = sample_scene(scenario, 11, 30, 10.0, CAM)
        b = sample_scene(scenario, 11, 30, 10.0, CAM)
        assert a.ego_motion == b.ego_motion and a.road == b.road
        for ca, cb in zip(a.cyclists, b.cyclists, strict=True):
            assert ca.bike == cb.bike and ca.collision_time == cb.collision_time
            assert np.array_equal(ca.motion.contacts(a.times)[0], cb.motion.contacts(b.times)[0])


@pytest.mark.parametrize('kwargs, match', [
    (dict(scenario='bogus'), "unknown scenario 'bogus'"),
    (dict(frames=0), 'frames must be >= 1'),
    (dict(fps=0.0), 'fps must be > 0'),
    (dict(fps=-5.0), 'fps must be > 0'),
    (dict(scenario='crossing_collision', frames=5), 'needs a sequence of at least'),
])
def test_bad_arguments_are_refused_clearly(kwargs, match) -> None:
    args = dict(scenario='oncoming', seed=0, frames=20, fps=10.0, camera=CAM)
    args.update(kwargs)
    with pytest.raises(ValueError, match=match):
        sample_scene(**args)


def test_short_clips_of_clear_scenarios_and_random_work() -> None:
    for scenario in ('crossing_clear', 'same_direction', 'oncoming', 'kerb_stop', 'multi',
                     'random'):
        scene = sample_scene(scenario, 3, 1, 10.0, CAM)
        assert scene.frames == 1 and scene.cyclists
        assert all(c.collision_time is None for c in scene.cyclists)
