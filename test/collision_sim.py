"""Test-only scenes for the collision stage: known 3D cyclist motion -> exact wheel ellipses.

The product's scenario generator is the renderer (cyclist_state_ros.data.synth); this one exists so
the geometry, tracking and collision tests do not depend on it: a straight-line cyclist, an ego at
constant speed and yaw rate, wheels projected with CameraModel.project_tyre (the tyre's outline
over a TREAD_WIDTH tread, the predictor's default tyre width).
"""
from __future__ import annotations

from dataclasses import dataclass, field
import math

import numpy as np

from cyclist_state_ros.core.camera import CameraModel, tdcb_default_camera
from cyclist_state_ros.core.ego import EgoVehicle
from cyclist_state_ros.core.tracking import FrameInput
from cyclist_state_ros.core.types import Ellipse, WHEEL_FRONT, WHEEL_REAR
from cyclist_state_ros.core.wheel_geometry import WheelGeometryParams

TREAD_WIDTH = WheelGeometryParams().tyre_width


@dataclass
class SimFrame:
    time: float
    frame: FrameInput
    truth_xy: np.ndarray      # cyclist midpoint in this frame's base_link
    truth_velocity: np.ndarray
    truth_heading: float


@dataclass
class SimScene:
    camera: CameraModel
    ego: EgoVehicle
    ego_speed: float
    ego_yaw_rate: float
    frames: list[SimFrame] = field(default_factory=list)
    collision_time: float | None = None


def wheel_ellipse(camera: CameraModel, xy: np.ndarray, heading: float, radius: float,
                  lean: float = 0.0) -> Ellipse | None:
    """A wheel standing on the road at xy, leaning by `lean` (+ to its left) about its contact."""
    sl, cl = math.sin(lean), math.cos(lean)
    up = np.array([-math.sin(heading) * sl, math.cos(heading) * sl, cl])
    normal = np.array([-math.sin(heading) * cl, math.cos(heading) * cl, -sl])
    return camera.project_tyre(np.array([xy[0], xy[1], 0.0]) + radius * up, normal, radius,
                               TREAD_WIDTH)


def straight_scene(start_xy: tuple[float, float], heading: float, speed: float, ego_speed: float,
                   duration: float = 4.0, fps: float = 10.0, wheel_diameter: float = 0.66,
                   wheelbase: float = 1.05, noise_px: float = 0.0, seed: int = 0,
                   ego_yaw_rate: float = 0.0, labels: bool = True,
                   camera: CameraModel | None = None) -> SimScene:
    """A cyclist on a straight line in the world (base_link at t = 0), ego on an arc."""
    return turning_scene(start_xy, heading, speed, ego_speed, turn_start=math.inf, turn_rate=0.0,
                         duration=duration, fps=fps, wheel_diameter=wheel_diameter,
                         wheelbase=wheelbase, noise_px=noise_px, seed=seed,
                         ego_yaw_rate=ego_yaw_rate, labels=labels, camera=camera)


def turning_scene(start_xy: tuple[float, float], heading: float, speed: float, ego_speed: float,
                  turn_start: float, turn_rate: float, duration: float = 4.0, fps: float = 10.0,
                  wheel_diameter: float = 0.66, wheelbase: float = 1.05, noise_px: float = 0.0,
                  seed: int = 0, ego_yaw_rate: float = 0.0, labels: bool = True,
                  camera: CameraModel | None = None) -> SimScene:
    """A cyclist riding straight, then from turn_start on a circle at turn_rate (rad/s, + left),
    leaning into it as a bicycle does (tan(lean) = speed * turn_rate / g)."""
    camera = camera or tdcb_default_camera(1024, 512)
    rng = np.random.default_rng(seed)
    ego = EgoVehicle()
    scene = SimScene(camera=camera, ego=ego, ego_speed=ego_speed, ego_yaw_rate=ego_yaw_rate)
    r = wheel_diameter / 2
    lean_turning = math.atan(speed * turn_rate / 9.81)
    for k in range(int(round(duration * fps)) + 1):
        t = k / fps
        t_straight = min(t, turn_start)
        t_turn = t - t_straight
        mid_w = (np.asarray(start_xy, dtype=float)
                 + speed * t_straight * np.array([math.cos(heading), math.sin(heading)]))
        head_w = heading + turn_rate * t_turn
        if t_turn > 0 and abs(turn_rate) > 1e-9:
            radius = speed / turn_rate
            mid_w = mid_w + radius * np.array([math.sin(head_w) - math.sin(heading),
                                               math.cos(heading) - math.cos(head_w)])
        lean = lean_turning if t_turn > 0 else 0.0
        # Ego pose in the world, then the cyclist in the ego's base_link.
        yaw = ego_yaw_rate * t
        if abs(ego_yaw_rate) < 1e-9:
            ex, ey = ego_speed * t, 0.0
        else:
            ex = ego_speed / ego_yaw_rate * math.sin(yaw)
            ey = ego_speed / ego_yaw_rate * (1 - math.cos(yaw))
        c, s = math.cos(yaw), math.sin(yaw)
        to_base = np.array([[c, s], [-s, c]])
        mid = to_base @ (mid_w - (ex, ey))
        h_base = head_w - yaw
        hb = np.array([math.cos(h_base), math.sin(h_base)])
        if scene.collision_time is None and ego.contains(mid):
            scene.collision_time = t
        ellipses, wheel_labels = [], []
        for label, sign in ((WHEEL_FRONT, 0.5), (WHEEL_REAR, -0.5)):
            e = wheel_ellipse(camera, mid + sign * wheelbase * hb, h_base, r, lean)
            inside = e is not None and 0 <= e.center_x < camera.width \
                and 0 <= e.center_y < camera.height
            if not inside:
                continue
            if noise_px > 0:
                n = rng.normal(0.0, noise_px, 5)
                e = Ellipse(e.center_x + n[0], e.center_y + n[1], max(e.semi_major + n[2], 1.0),
                            max(e.semi_minor + n[3], 0.5),
                            e.angle + n[4] / max(e.semi_major, 1.0))
            ellipses.append(e)
            wheel_labels.append(label if labels else 0)
        frame = FrameInput(ellipses, np.array(wheel_labels, int))
        velocity_w = speed * np.array([math.cos(head_w), math.sin(head_w)])
        scene.frames.append(SimFrame(time=t, frame=frame,
                                     truth_xy=mid, truth_velocity=to_base @ velocity_w,
                                     truth_heading=h_base))
    return scene


def crossing_collision(noise_px: float = 1.0, seed: int = 0, ego_speed: float = 8.0) -> SimScene:
    """A cyclist from the right crossing so that the car's front meets it at t ~ 3.2 s."""
    t_meet, speed = 3.2, 4.0
    x_meet = ego_speed * t_meet + 3.0  # ahead of the rear axle at the meeting time
    return straight_scene((x_meet, -speed * t_meet), math.pi / 2, speed, ego_speed,
                          duration=4.0, noise_px=noise_px, seed=seed)


def crossing_clear(noise_px: float = 1.0, seed: int = 0, ego_speed: float = 8.0) -> SimScene:
    """The same crossing, 2 s earlier: the cyclist is well past the car's path when it arrives."""
    t_meet, speed = 3.2, 4.0
    x_meet = ego_speed * t_meet + 3.0
    return straight_scene((x_meet, -speed * (t_meet - 2.0)), math.pi / 2, speed, ego_speed,
                          duration=4.0, noise_px=noise_px, seed=seed)
