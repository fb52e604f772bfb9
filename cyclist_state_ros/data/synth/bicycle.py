"""3D bicycle and rider model: true 3D wheel circles (the front one steers), frame tubes, rider.

Local frame of the bicycle: origin at the rear wheel's contact point, x forward along the frame,
y left, z up. The steering axis is taken vertical through the front contact point (no trail), so
the steered front wheel stays a circle of the tyre's outer radius standing on the road at the
front contact point. Parts are Primitives in base_link; wheels also come back as exact circles
(center, normal, radius) for the ground-truth ellipses.
"""
from __future__ import annotations

from dataclasses import dataclass
import math

import numpy as np

from cyclist_state_ros.data.synth.primitives import (FRAME, HUB, RIDER, RIM, SPOKE, TYRE,
                                                     Primitive, circle_points)
from cyclist_state_ros.data.synth.scenarios import BicycleSpec


@dataclass
class BicyclePose:
    rear_x: float  # base_link of the current frame
    rear_y: float
    heading: float  # frame direction in base_link
    steer: float  # front wheel yaw relative to the frame
    wheel_angle: float  # rad the wheels have turned
    crank_angle: float
    lean: float = 0.0  # rad, roll about the line through the contact points (+ leans left)


@dataclass
class WheelCircle:
    key: tuple[int, int]  # (cyclist index, 0 rear / 1 front)
    center: np.ndarray  # base_link
    normal: np.ndarray
    radius: float  # tyre outer radius
    # Outer-contour points of the tyre (base_link), the ones drawn, for visibility counting.
    contour: np.ndarray
    e1: np.ndarray | None = None  # in-plane axes: e1 horizontal along the wheel, e2 "up"
    e2: np.ndarray | None = None
    tread_width: float = 0.0  # m: the tyre's width (a round cross-section: a torus)


def _shade(color: tuple[int, int, int], factor: float) -> tuple[int, int, int]:
    return tuple(int(np.clip(c * factor, 0, 255)) for c in color)


def _two_link_knee(hip: np.ndarray, foot: np.ndarray, thigh: float, shin: float) -> np.ndarray:
    """Knee of a leg in the bicycle's x-z plane, bent forward."""
    d = foot - hip
    dist = float(np.linalg.norm(d[[0, 2]]))
    dist = min(max(dist, 1e-3), thigh + shin - 1e-3)
    u = np.array([d[0], 0.0, d[2]]) / max(np.linalg.norm(d[[0, 2]]), 1e-9)
    a = (thigh ** 2 - shin ** 2 + dist ** 2) / (2 * dist)
    h = math.sqrt(max(thigh ** 2 - a ** 2, 0.0))
    perp = np.array([-u[2], 0.0, u[0]])  # u rotated by +90 deg in x-z
    if perp[0] < 0:
        perp = -perp  # knees point forward
    knee = hip + a * u + h * perp
    knee[1] = 0.5 * (hip[1] + foot[1])
    return knee


def _frame_rotation(pose: BicyclePose) -> np.ndarray:
    """Local bicycle frame -> base_link: the heading, then the lean (a roll about the local x
    axis, through both contact points, so they stay on the road)."""
    c, sn = math.cos(pose.heading), math.sin(pose.heading)
    cl, sl = math.cos(pose.lean), math.sin(pose.lean)
    roll = np.array([[1.0, 0.0, 0.0], [0.0, cl, -sl], [0.0, sl, cl]])
    return np.array([[c, -sn, 0.0], [sn, c, 0.0], [0.0, 0.0, 1.0]]) @ roll.T


def wheel_circles(spec: BicycleSpec, pose: BicyclePose, index: int = 0,
                  contour_points: int = 64) -> list[WheelCircle]:
    """The exact 3D tyre circles (rear, front) of a bicycle in this pose, base_link.

    Their images are the ground-truth ellipses: CameraModel.project_tyre(center, normal, radius,
    tread_width), the tyre's outline (a tyre's cross-section is about round: tread width =
    tyre height, the tyre a torus).
    """
    R = spec.wheel_diameter / 2
    rot = _frame_rotation(pose)
    origin = np.array([pose.rear_x, pose.rear_y, 0.0])
    out = []
    for wi, (hub_x, yaw) in enumerate(((0.0, 0.0), (spec.wheelbase, pose.steer))):
        center = rot @ np.array([hub_x, 0.0, R]) + origin
        e1 = rot @ np.array([math.cos(yaw), math.sin(yaw), 0.0])
        e2 = rot @ np.array([0.0, 0.0, 1.0])
        normal = rot @ np.array([-math.sin(yaw), math.cos(yaw), 0.0])
        out.append(WheelCircle((index, wi), center, normal, R,
                               circle_points(center, e1, e2, R, contour_points), e1, e2,
                               tread_width=spec.tyre_height))
    return out


def bicycle_primitives(spec: BicycleSpec, pose: BicyclePose, index: int, light: float,
                       circle_points_n: int, spoke_alpha: float = 1.0
                       ) -> tuple[list[Primitive], list[WheelCircle]]:
    """Primitives of bicycle and rider in base_link, plus the two wheel circles.

    spoke_alpha (0..1): how visible the spokes are at this image size (they are far thinner
    than a pixel at a distance; drawn 1 px wide, their colour is faded toward the road's).
    """
    R = spec.wheel_diameter / 2
    L = spec.wheelbase
    s = spec.rider_scale
    rot = _frame_rotation(pose)
    origin = np.array([pose.rear_x, pose.rear_y, 0.0])

    def world(p: np.ndarray) -> np.ndarray:
        return np.asarray(p, dtype=float) @ rot.T + origin

    prims: list[Primitive] = []
    wheels: list[WheelCircle] = []
    frame_col = _shade(spec.frame_color, light)
    tube_r = 0.018
    # Key frame points (local).
    rear_hub = np.array([0.0, 0.0, R])
    front_hub = np.array([L, 0.0, R])
    bb = np.array([0.40 * L, 0.0, max(R - 0.07, 0.2)])
    seat_dir = np.array([-math.cos(math.radians(73)), 0.0, math.sin(math.radians(73))])
    seat_top = bb + spec.frame_size * seat_dir
    head_dir = np.array([-math.cos(math.radians(71)), 0.0, math.sin(math.radians(71))])
    head_bottom = front_hub + (0.30 + 0.1 * R) * head_dir
    head_top = head_bottom + 0.14 * head_dir
    saddle = seat_top + np.array([0.0, 0.0, 0.08 * s])
    cs, ss = math.cos(pose.steer), math.sin(pose.steer)
    steer_rot = np.array([[cs, -ss, 0.0], [ss, cs, 0.0], [0.0, 0.0, 1.0]])
    bar_center = head_top + np.array([0.03, 0.0, 0.06])
    grips = [bar_center + steer_rot @ np.array([-0.05, side * 0.27, 0.0]) for side in (1, -1)]

    # Wheels: tyre ring, rim ring, spokes, hub. Rear: plane x-z; front: rotated by steering.
    tyre_col = _shade(spec.tyre_color, light)
    rim_col = _shade(spec.rim_color, light)
    for wi, wheel in enumerate(wheel_circles(spec, pose, index, circle_points_n)):
        center, e1, e2 = wheel.center, wheel.e1, wheel.e2
        inner = circle_points(center, e1, e2, R - spec.tyre_height, circle_points_n)
        rim_in = circle_points(center, e1, e2, R - spec.tyre_height - spec.rim_depth,
                               circle_points_n)
        key = wheel.key
        wheels.append(wheel)
        if spec.spokes and spoke_alpha > 0.05:
            spoke_col = tuple(int(a * spoke_alpha + b * (1 - spoke_alpha)) for a, b in
                              zip(_shade((175, 175, 175), light), _shade((95, 95, 95), light)))
            ends = circle_points(center, e1, e2, R - spec.tyre_height - spec.rim_depth * 0.5,
                                 spec.spokes, phase=pose.wheel_angle)
            hub_pts = circle_points(center, e1, e2, 0.03, spec.spokes,
                                    phase=pose.wheel_angle + 0.35)
            pairs = np.stack([hub_pts, ends], axis=1).reshape(-1, 3)
            prims.append(Primitive('segments', [pairs], spoke_col, SPOKE,
                                   radius=0.0012, min_px=1.0, casts_shadow=False, group=wi,
                                   order=0))
        elif spec.spokes == 0:  # disc or tri-spoke wheel: three wide blades
            ends = circle_points(center, e1, e2, R - spec.tyre_height, 3, phase=pose.wheel_angle)
            for b in ends:
                prims.append(Primitive('tube', [np.stack([center, b])], rim_col, SPOKE,
                                       radius=0.02, group=wi, order=0))
        prims.append(Primitive('poly', [inner, rim_in], rim_col, RIM, group=wi, order=1))
        # The tyre is a round tube (a torus) of the tread's width: seen edge-on, a band with
        # round ends, not a line; from the side its outer circle.
        tube = 0.5 * wheel.tread_width
        centre_line = circle_points(center, e1, e2, R - tube, circle_points_n)
        prims.append(Primitive('poly', [centre_line], tyre_col, TYRE, wheel_key=key, group=wi,
                               order=2, tube_radius=tube))
        if spec.sidewall_color is not None:  # tan or reflective sidewall band inside the tread
            band_out = circle_points(center, e1, e2, R - 0.35 * spec.tyre_height, circle_points_n)
            band_in = circle_points(center, e1, e2, R - 0.9 * spec.tyre_height, circle_points_n)
            prims.append(Primitive('poly', [band_out, band_in], _shade(spec.sidewall_color, light),
                                   TYRE, group=wi, order=2))
        prims.append(Primitive('sphere', [center.reshape(1, 3)], _shade((90, 90, 90), light),
                               HUB, radius=0.03, casts_shadow=False, group=wi, order=3))
        if spec.has_mudguards:
            arc = circle_points(center, e1, e2, R + 0.025, 24)
            upper = arc[np.sin(np.linspace(0, 2 * np.pi, 24, endpoint=False)) > 0.2]
            order = np.argsort(np.arctan2(*(upper - center)[:, [2, 0]].T))
            prims.append(Primitive('tube', [upper[order]], frame_col, FRAME, radius=0.012))

    # Frame tubes.
    fork_top = head_bottom
    tubes = [(bb, rear_hub), (seat_top - 0.04 * seat_dir, rear_hub), (bb, seat_top),
             (seat_top - 0.06 * seat_dir, head_top), (bb, head_bottom), (head_bottom, head_top)]
    for a, b in tubes:
        prims.append(Primitive('tube', [world(np.stack([a, b]))], frame_col, FRAME, radius=tube_r))
    fork_end = front_hub
    prims.append(Primitive('tube', [world(np.stack([fork_top, fork_end]))], frame_col, FRAME,
                           radius=0.014))
    prims.append(Primitive('tube', [world(np.stack([head_top, bar_center]))], frame_col, FRAME,
                           radius=0.014))
    prims.append(Primitive('tube', [world(np.stack(grips))], _shade((40, 40, 40), light), FRAME,
                           radius=0.012))
    prims.append(Primitive('tube', [world(np.stack([saddle + [-0.12, 0, 0],
                                                    saddle + [0.1, 0, -0.01]]))],
                           _shade((30, 30, 30), light), FRAME, radius=0.03))
    prims.append(Primitive('tube', [world(np.stack([seat_top, saddle]))],
                           _shade((120, 120, 120), light), FRAME, radius=0.012))
    if spec.has_basket:
        bc = head_top + np.array([0.18, 0.0, -0.05])
        box = [bc + np.array([dx, dy, dz]) for dx, dy, dz in
               ((-0.1, -0.17, -0.12), (0.1, -0.17, -0.12), (0.1, 0.17, -0.12),
                (-0.1, 0.17, -0.12))]
        top = [p + np.array([0, 0, 0.24]) for p in box]
        prims.append(Primitive('poly', [world(np.array(box[:2] + top[1::-1]))],
                               _shade((60, 110, 150), light), FRAME))
        prims.append(Primitive('poly', [world(np.array([box[1], box[2], top[2], top[1]]))],
                               _shade((50, 95, 130), light), FRAME))

    # Cranks, pedals and the rider.
    crank = 0.17
    thigh, shin = 0.46 * s, 0.47 * s
    hip_center = saddle + np.array([-0.02, 0.0, 0.05])
    lean = spec.torso_lean
    torso_len = 0.58 * s
    shoulder_center = hip_center + torso_len * np.array([math.sin(lean), 0.0, math.cos(lean)])
    shirt = _shade(spec.shirt_color, light)
    trousers = _shade(spec.trousers_color, light)
    skin = _shade(spec.skin_color, light)
    for side, phase in ((1.0, 0.0), (-1.0, math.pi)):
        a = pose.crank_angle + phase
        pedal = bb + np.array([crank * math.cos(a), side * 0.09, crank * math.sin(a)])
        prims.append(Primitive('tube', [world(np.stack([bb + [0, side * 0.05, 0], pedal]))],
                               _shade((70, 70, 70), light), FRAME, radius=0.01))
        hip = hip_center + np.array([0.0, side * 0.1, 0.0])
        foot = pedal + np.array([0.0, side * 0.02, 0.03])
        knee = _two_link_knee(hip, foot, thigh, shin)
        prims.append(Primitive('tube', [world(np.stack([hip, knee, foot]))], trousers, RIDER,
                               radius=0.065 * s))
        prims.append(Primitive('tube', [world(np.stack([foot + [-0.06, 0, -0.02],
                                                        foot + [0.08, 0, -0.02]]))],
                               _shade((25, 25, 25), light), RIDER, radius=0.04))
        shoulder = shoulder_center + np.array([0.0, side * 0.19 * s, 0.0])
        hand = grips[0 if side > 0 else 1]
        elbow = 0.5 * (shoulder + hand) + np.array([0.0, side * 0.05, -0.06])
        prims.append(Primitive('tube', [world(np.stack([shoulder, elbow, hand]))], shirt, RIDER,
                               radius=0.042 * s))
        prims.append(Primitive('sphere', [world(hand.reshape(1, 3))], skin, RIDER, radius=0.045))
    # Torso: a quad across the shoulders and a thick spine so it has depth from the side.
    w_hip, w_sh = 0.16 * s, 0.2 * s
    quad = np.stack([hip_center + [0, w_hip, 0], hip_center + [0, -w_hip, 0],
                     shoulder_center + [0, -w_sh, 0], shoulder_center + [0, w_sh, 0]])
    prims.append(Primitive('poly', [world(quad)], shirt, RIDER))
    prims.append(Primitive('tube', [world(np.stack([hip_center, shoulder_center]))], shirt, RIDER,
                           radius=0.12 * s))
    neck_dir = np.array([math.sin(lean * 0.4), 0.0, math.cos(lean * 0.4)])
    head = shoulder_center + 0.2 * s * neck_dir
    # Looking around: the head turns and tilts a little toward the side it looks to.
    head = head + np.array([0.02 * math.cos(spec.head_turn), 0.05 * math.sin(spec.head_turn), 0.0])
    prims.append(Primitive('sphere', [world(head.reshape(1, 3))], skin, RIDER, radius=0.105 * s))
    if spec.helmet_color is not None:
        prims.append(Primitive('sphere', [world((head + [0.0, 0.0, 0.035 * s]).reshape(1, 3))],
                               _shade(spec.helmet_color, light), RIDER, radius=0.115 * s))
    return prims, wheels


def circle_n_for(radius_px: float) -> int:
    """Points on a drawn circle so the polygon stays within ~0.05 px of the true ellipse."""
    # Chord sagitta r (1 - cos(pi / n)) <= 0.05 px.
    if radius_px <= 2:
        return 16
    n = math.pi / math.acos(max(1.0 - 0.05 / radius_px, -1.0))
    return int(np.clip(math.ceil(n), 16, 720))
