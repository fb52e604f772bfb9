"""Rendered wheels lie on their ground-truth ellipses; visibility and boxes follow occlusion."""
from __future__ import annotations

import math

import cv2
import numpy as np
import pytest

from cyclist_state_ros.core.camera import tdcb_default_camera
from cyclist_state_ros.core.ellipse import ellipse_points
from cyclist_state_ros.core.types import Ellipse
from cyclist_state_ros.data.synth.bicycle import BicyclePose, bicycle_primitives, circle_n_for
from cyclist_state_ros.data.synth.primitives import (FRAME, RIDER, TYRE, Primitive,
                                                     project_primitive, rasterize)
from cyclist_state_ros.data.synth.render import Effects, SequenceRenderer, object_draw_order
from cyclist_state_ros.data.synth.scenarios import sample_bicycle, sample_scene

CAM = tdcb_default_camera(512, 256)


def _nearest(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distance of each point of a (N, 2) to the nearest point of b (M, 2)."""
    return np.hypot(a[:, None, 0] - b[None, :, 0], a[:, None, 1] - b[None, :, 1]).min(axis=1)


def _edge_points(image: np.ndarray) -> np.ndarray:
    edges = cv2.Canny(cv2.cvtColor(image, cv2.COLOR_BGR2GRAY), 40, 120)
    return np.argwhere(edges > 0)[:, ::-1].astype(float)


@pytest.mark.parametrize('x, y, heading, steer, lean', [
    (9.0, 1.5, 1.3, 0.0, 0.0), (14.0, -3.0, -0.4, 0.3, 0.0), (7.0, 0.5, 2.9, -0.25, 0.0),
    (11.0, 2.0, 0.1, 0.2, 0.0), (8.0, -1.0, 1.7, 0.15, 0.3), (10.0, 1.0, -1.4, -0.1, -0.25)])
def test_tyre_alone_edges_lie_on_the_ground_truth_ellipse(x, y, heading, steer, lean) -> None:
    bike = sample_bicycle(np.random.default_rng(1))
    pose = BicyclePose(rear_x=x, rear_y=y, heading=heading, steer=steer, wheel_angle=0.4,
                       crank_angle=1.0, lean=lean)
    depth = math.hypot(x - CAM.x, y - CAM.y)
    n = circle_n_for(CAM.fx * bike.wheel_diameter / 2 / depth)
    prims, wheels = bicycle_primitives(bike, pose, 0, 1.0, n)
    for wheel in wheels:
        # Leaning or not, each wheel stands on the road at its contact point.
        lowest = wheel.contour[:, 2].min()
        assert abs(lowest) < 1e-3
        tyre = next(p for p in prims if p.part == TYRE and p.wheel_key == wheel.key)
        image = np.full((CAM.height, CAM.width, 3), 180, np.uint8)
        rasterize(image, project_primitive(CAM, tyre))
        # The tyre is a torus of the tread's width: its outline is the ground truth, its
        # opening the tube's centre circle shrunk by the tube's image radius.
        assert wheel.tread_width == bike.tyre_height
        outer = CAM.project_tyre(wheel.center, wheel.normal, wheel.radius, wheel.tread_width)
        tube = 0.5 * wheel.tread_width
        mid = CAM.project_circle(wheel.center, wheel.normal, wheel.radius - tube)
        shrink = outer.semi_major - mid.semi_major
        inner = Ellipse(mid.center_x, mid.center_y, mid.semi_major - shrink,
                        max(mid.semi_minor - shrink, 0.1), mid.angle)
        pts = _edge_points(image)
        assert len(pts) > 20
        d_outer = _nearest(pts, ellipse_points(outer, 3000))
        d_inner = _nearest(pts, ellipse_points(inner, 3000))
        # Every edge pixel belongs to the outer or the inner contour of the tyre ring ...
        assert np.mean(np.minimum(d_outer, d_inner)) < 1.0
        assert np.mean(d_outer[d_outer < d_inner]) < 1.0
        # ... and edges trace the whole outer contour (inside the image).
        curve = ellipse_points(outer, 200)
        curve = curve[(curve[:, 0] > 2) & (curve[:, 0] < CAM.width - 3) & (curve[:, 1] > 2)
                      & (curve[:, 1] < CAM.height - 3)]
        assert len(curve) > 50
        assert np.mean(_nearest(curve, pts) < 1.5) > 0.95


def _plain_effects() -> Effects:
    return Effects(gain=np.ones(3), gamma=1.0, blur_length=0.0, blur_angle=0.0, defocus=0.0,
                   noise_sigma=0.0, jpeg_quality=None, vignette=0.0)


def test_wheels_in_full_frames_lie_on_their_ellipses() -> None:
    cam = tdcb_default_camera(1024, 512)
    checked = 0
    for seed, scenario in ((2, 'crossing_clear'), (4, 'kerb_stop'), (5, 'multi')):
        scene = sample_scene(scenario, seed, 30, 10.0, cam)
        renderer = SequenceRenderer(scene, cam, seed)
        renderer.effects = _plain_effects()
        renderer.noise[:] = 0
        renderer.vignette[:] = 1
        renderer.luts = [np.arange(256, dtype=np.uint8)] * 3
        # A light road so the dark tyre contrasts with it all round (on real-looking dark
        # asphalt the tyre's outer edge is often too faint for Canny).
        renderer.texture.image[:] = 200
        renderer.texture.blurred[:] = 200
        for i in range(0, 30, 6):
            frame = renderer.render(i)
            pts = _edge_points(frame.image)
            for wt in frame.truth.wheels:
                e = wt.ellipse
                # Small or edge-on rings: the edges of their two contours merge.
                if wt.visible_fraction < 0.95 or e.semi_minor < 12:
                    continue
                curve = ellipse_points(e, 180)
                near = pts[(np.abs(pts[:, 0] - e.center_x) < e.semi_major + 3)
                           & (np.abs(pts[:, 1] - e.center_y) < e.semi_major + 3)]
                # Edge pixels near the contour lie on it; most of the contour has one within
                # 1.5 px (a leg, a pedal or the wheel's own shadow on the road hide some).
                bike = next(c.bike for c in scene.cyclists if c.trackid == wt.trackid)
                shrink = 1.0 - bike.tyre_height / (bike.wheel_diameter / 2)
                inner = Ellipse(e.center_x, e.center_y, e.semi_major * shrink,
                                e.semi_minor * shrink, e.angle)  # close enough to tell apart
                d = _nearest(near, ellipse_points(e, 2000))
                d_in = _nearest(near, ellipse_points(inner, 2000))
                outer_edges = (d < d_in) & (d < 3.0)
                # Frame tubes, legs and pedals cross the contour, so a robust statistic.
                assert np.median(d[outer_edges]) < 0.8, (scenario, i, wt)
                assert np.mean(_nearest(curve, near) < 1.5) > 0.6, (scenario, i, wt)
                checked += 1
    assert checked >= 5


def test_visible_fraction_counts_occluders_and_borders() -> None:
    scene = sample_scene('same_direction', 3, 10, 10.0, CAM)
    renderer = SequenceRenderer(scene, CAM, 3)
    bike = scene.cyclists[0].bike
    pose = BicyclePose(rear_x=8.0, rear_y=0.0, heading=math.pi / 2, steer=0.0, wheel_angle=0.0,
                       crank_angle=0.0)
    prims, wheels = bicycle_primitives(bike, pose, 0, 1.0, 200)
    rear = wheels[0]
    # The wheels alone (the own frame and rider: test_synth_visibility.py), in draw order.
    order = object_draw_order([pr for pr in (project_primitive(CAM, p, 0) for p in prims)
                               if pr is not None and pr.part not in (FRAME, RIDER)])
    tyre_pos = next(i for i, pr in enumerate(order) if pr.wheel_key == rear.key)
    # The other wheel here does not overlap.
    assert renderer._visible_fraction(order, tyre_pos, rear, 0) == pytest.approx(1.0)
    # A wall of another object in front of the left half of the rear wheel.
    c = rear.center
    x = c[0] - 1.0
    wall = Primitive('poly', [np.array([[x, c[1] + 2.0, -1.0], [x, c[1] + 2.0, 3.0],
                                        [x, c[1], 3.0], [x, c[1], -1.0]])], (0, 0, 0))
    occluder = project_primitive(CAM, wall, owner=1)
    vis = renderer._visible_fraction(order + [occluder], tyre_pos, rear, 0)
    assert 0.4 < vis < 0.6
    # The same wall drawn before the wheel (farther away) hides nothing.
    assert renderer._visible_fraction([occluder] + order, tyre_pos + 1, rear, 0) == \
        pytest.approx(1.0)


def test_boxes_cover_the_cyclist_and_flag_the_border() -> None:
    scene = sample_scene('crossing_collision', 1, 40, 10.0, CAM)
    renderer = SequenceRenderer(scene, CAM, 1)
    seen_out = False
    for i in range(0, 40, 2):
        frame = renderer.render(i)
        for box in frame.boxes:
            x0, y0, x1, y1 = box.box
            assert 0 <= x0 < x1 <= CAM.width - 1 and 0 <= y0 < y1 <= CAM.height - 1
            for wt in frame.truth.wheels:
                if wt.trackid == box.trackid and wt.visible_fraction > 0.99:
                    e = wt.ellipse
                    assert x0 - 1 <= e.center_x - e.semi_minor and e.center_x + e.semi_minor \
                        <= x1 + 1
            seen_out |= box.out_of_image
    assert seen_out  # the colliding cyclist ends up against the image border


def test_wheel_circles_without_rendering_match_the_rendered_truth() -> None:
    from cyclist_state_ros.data.synth.render import cyclist_wheel_circles
    scene = sample_scene('turn_across', 4, 40, 10.0, CAM)
    renderer = SequenceRenderer(scene, CAM, 4)
    compared = 0
    for i in range(0, 40, 4):
        frame = renderer.render(i)
        circles = cyclist_wheel_circles(scene, 0, i / 10.0)
        for wt in frame.truth.wheels:
            c = circles[0 if wt.wheel == 2 else 1]
            e = CAM.project_tyre(c.center, c.normal, c.radius, c.tread_width)
            assert e == wt.ellipse
            compared += 1
    assert compared >= 10
