"""visible_fraction counts the cyclist's own rider and frame drawn over a wheel, as the image shows;
the ground truth carries each bicycle's lean."""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from cyclist_state_ros.core.camera import tdcb_default_camera
from cyclist_state_ros.core.types import WHEEL_REAR
from cyclist_state_ros.data.groundtruth import (CyclistTruth, EgoTruth, FrameTruth, SequenceTruth,
                                                read_ground_truth, write_ground_truth)
from cyclist_state_ros.data.synth import render as render_module
from cyclist_state_ros.data.synth.bicycle import BicyclePose, bicycle_primitives
from cyclist_state_ros.data.synth.primitives import FRAME, RIDER, project_primitive
from cyclist_state_ros.data.synth.render import (Effects, SequenceRenderer, cyclist_wheel_circles,
                                                 object_draw_order)
from cyclist_state_ros.data.synth.scenarios import sample_scene

CAM = tdcb_default_camera(1024, 512)


def _plain(renderer: SequenceRenderer) -> None:
    """No camera effects, so two renders differ only where the scene differs."""
    renderer.effects = Effects(gain=np.ones(3), gamma=1.0, blur_length=0.0, blur_angle=0.0,
                               defocus=0.0, noise_sigma=0.0, jpeg_quality=None, vignette=0.0)
    renderer.noise[:] = 0
    renderer.vignette[:] = 1
    renderer.luts = [np.arange(256, dtype=np.uint8)] * 3


def _hidden_in_image(with_own: np.ndarray, without_own: np.ndarray, circle, tyre_height: float
                     ) -> float:
    """Share (by image arc length) of a ring just inside the tyre's outer contour whose pixels
    change when the cyclist's frame and rider are left out: what they visibly cover."""
    t = np.linspace(0.0, 2 * np.pi, 720, endpoint=False)[:, None]
    ring = circle.center + (circle.radius - 0.25 * tyre_height) * (np.cos(t) * circle.e1
                                                                   + np.sin(t) * circle.e2)
    uv, _ = CAM.project(ring)
    seg = np.hypot(*np.diff(np.vstack([uv, uv[:1]]), axis=0).T)
    weight = 0.5 * (seg + np.roll(seg, 1))
    px = np.round(uv).astype(int)
    inside = (px[:, 0] >= 0) & (px[:, 0] < CAM.width) & (px[:, 1] >= 0) & (px[:, 1] < CAM.height)
    assert inside.all()  # only wheels wholly in the image are compared
    diff = np.abs(with_own.astype(int) - without_own.astype(int)).sum(axis=2)
    changed = diff[px[:, 1], px[:, 0]] > 40
    return float(weight[changed].sum() / weight.sum())


@pytest.mark.parametrize('scenario, seed', [('same_direction', 5), ('same_direction', 6),
                                            ('crossing_clear', 3), ('crossing_clear', 8)])
def test_own_rider_and_frame_hide_the_contour_as_in_the_image(monkeypatch, scenario, seed) -> None:
    """Render each frame with and without the cyclist's frame and rider: the drop in
    visible_fraction matches the share of the contour whose pixels they change."""
    scene = sample_scene(scenario, seed, 20, 10.0, CAM)
    renderer = SequenceRenderer(scene, CAM, seed)
    _plain(renderer)
    draw_all = render_module.bicycle_primitives

    def wheels_only(*args, **kwargs):
        prims, wheels = draw_all(*args, **kwargs)
        return [p for p in prims if p.part not in (FRAME, RIDER)], wheels

    bike = scene.cyclists[0].bike
    drops = []
    for i in (5, 15):
        full = renderer.render(i)
        monkeypatch.setattr(render_module, 'bicycle_primitives', wheels_only)
        bare = renderer.render(i)
        monkeypatch.setattr(render_module, 'bicycle_primitives', draw_all)
        circles = cyclist_wheel_circles(scene, 0, i / scene.fps)
        for wt, wt_bare in zip(full.truth.wheels, bare.truth.wheels):
            assert (wt.trackid, wt.wheel) == (wt_bare.trackid, wt_bare.wheel)
            # Only wheels nothing else hides; edge-on rings have no tyre band to probe.
            if wt_bare.visible_fraction < 0.999 or wt.ellipse.semi_minor < 3.0:
                continue
            drop = wt_bare.visible_fraction - wt.visible_fraction
            circle = circles[0 if wt.wheel == WHEEL_REAR else 1]
            seen = _hidden_in_image(full.image, bare.image, circle, bike.tyre_height)
            # The probe ring lies a little inside the contour, where tubes meeting near the rim
            # (fork, down tube at the head tube) cover a bit more than at the contour itself.
            assert drop == pytest.approx(seen, abs=0.12), (i, wt.wheel, drop, seen)
            drops.append((wt.wheel, drop, wt.visible_fraction))
    assert len(drops) >= 2
    if scenario == 'same_direction':
        # Riding away: the rear mudguard or frame, and the legs in front of the front wheel,
        # hide a large part of the contours (before, both counted as fully visible).
        assert max(d for _w, d, _v in drops) > 0.3
        assert any(w == WHEEL_REAR and v < 0.8 for w, _d, v in drops)
    else:
        # Side views: frame tubes and a foot cross the contour in a few places only.
        assert all(v > 0.7 for _w, _d, v in drops)


def test_side_view_without_occluders_stays_nearly_visible() -> None:
    """A bicycle seen square from the side: its own tubes, mudguards and the forward foot cross
    the contours in a few places, so the fractions drop below 1 but stay near it."""
    scene = sample_scene('same_direction', 3, 10, 10.0, CAM)
    renderer = SequenceRenderer(scene, CAM, 3)
    bike = scene.cyclists[0].bike
    pose = BicyclePose(rear_x=8.0, rear_y=0.5, heading=math.pi / 2, steer=0.0, wheel_angle=0.0,
                       crank_angle=0.0)
    prims, wheels = bicycle_primitives(bike, pose, 0, 1.0, 200)
    projected = object_draw_order([pr for pr in (project_primitive(CAM, p, 0) for p in prims)
                                   if pr is not None])
    for wheel in wheels:
        pos = next(i for i, pr in enumerate(projected) if pr.wheel_key == wheel.key)
        vis = renderer._visible_fraction(projected, pos, wheel, 0)
        assert 0.75 < vis < 0.99, (wheel.key, vis)
    # The same wheels with the rider and frame drawn behind them: fully visible.
    behind = [pr for pr in projected if pr.part in (FRAME, RIDER)]
    rest = [pr for pr in projected if pr.part not in (FRAME, RIDER)]
    for wheel in wheels:
        order = behind + rest
        pos = next(i for i, pr in enumerate(order) if pr.wheel_key == wheel.key)
        assert renderer._visible_fraction(order, pos, wheel, 0) == pytest.approx(1.0)


def test_ground_truth_lean_matches_the_leaned_wheels() -> None:
    scene = sample_scene('turn_across', 4, 40, 10.0, CAM)
    renderer = SequenceRenderer(scene, CAM, 4)
    leans = []
    for i in range(0, 40, 3):
        truth = renderer.render(i).truth
        cyclist = truth.cyclists[0]
        rear = cyclist_wheel_circles(scene, 0, i / scene.fps)[0]
        # The rear wheel's "up" axis tilts toward the bicycle's left by the lean angle.
        left = np.array([-math.sin(cyclist.heading), math.cos(cyclist.heading), 0.0])
        expected = math.atan2(float(rear.e2 @ left), float(rear.e2[2]))
        assert cyclist.lean == pytest.approx(expected, abs=1e-6)
        leans.append(cyclist.lean)
    assert max(abs(v) for v in leans) > 0.02  # the turn leans the bicycle


def test_ground_truth_without_lean_still_reads(tmp_path: Path) -> None:
    cyclist = CyclistTruth(trackid='cyclist_000001', x=5.0, y=1.0, vx=0.0, vy=4.0, heading=1.5,
                           speed=4.0, wheel_diameter=0.7, wheelbase=1.05, lean=0.1)
    truth = SequenceTruth(sequence='s', scenario='turn_across', seed=1, fps=10.0, image_width=64,
                          image_height=32, camera={}, ego_vehicle={},
                          frames=[FrameTruth(frame=0, time=0.0, ego=EgoTruth(0, 0, 0, 5.0, 0.0),
                                             cyclists=[cyclist])])
    path = tmp_path / 'truth.json'
    write_ground_truth(path, truth)
    assert read_ground_truth(path).frames[0].cyclists[0].lean == pytest.approx(0.1)
    data = json.loads(path.read_text())
    del data['frames'][0]['cyclists'][0]['lean']  # a file written before the field existed
    path.write_text(json.dumps(data))
    assert read_ground_truth(path).frames[0].cyclists[0].lean == 0.0
