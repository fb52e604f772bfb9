"""The one place that converts between core dataclasses and ROS messages.

Core code (cyclist_state_ros.core) never sees a message; nodes and bag tools never build a message
field by field themselves.
"""
from __future__ import annotations

import math
from typing import Iterable, Sequence

from builtin_interfaces.msg import Time
from geometry_msgs.msg import Point, Vector3
from nav_msgs.msg import Odometry
import numpy as np
from sensor_msgs.msg import CameraInfo
from std_msgs.msg import Header

from cyclist_state_msgs.msg import (CollisionWarning as CollisionWarningMsg,
                                    CollisionWarningArray, CyclistState as CyclistStateMsg,
                                    CyclistStateArray, WheelDetection as WheelDetectionMsg,
                                    WheelDetectionArray, WheelEllipse as WheelEllipseMsg,
                                    WheelEllipseArray)
from cyclist_state_ros.core.camera import CameraModel
from cyclist_state_ros.core.types import (CollisionWarning, CyclistState, Ellipse, LEVEL_NONE,
                                          WheelDetection, WheelEllipse)

BASE_FRAME = 'base_link'
CAMERA_FRAME = 'camera_optical'


def stamp_to_ns(stamp: Time) -> int:
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def ns_to_stamp(ns: int) -> Time:
    return Time(sec=int(ns // 1_000_000_000), nanosec=int(ns % 1_000_000_000))


def make_header(stamp_ns: int, frame_id: str) -> Header:
    return Header(stamp=ns_to_stamp(stamp_ns), frame_id=frame_id)


def base_header(image_header: Header) -> Header:
    """The image's stamp in base_link: outputs in the vehicle frame keep the source stamp."""
    return Header(stamp=image_header.stamp, frame_id=BASE_FRAME)


# --- wheel detections -----------------------------------------------------------------------

def detections_to_msg(header: Header, image_width: int, image_height: int,
                      detections: Iterable[WheelDetection]) -> WheelDetectionArray:
    return WheelDetectionArray(
        header=header, image_width=int(image_width), image_height=int(image_height),
        detections=[WheelDetectionMsg(x_min=float(d.x_min), y_min=float(d.y_min),
                                      x_max=float(d.x_max), y_max=float(d.y_max),
                                      score=float(d.score), wheel=int(d.wheel),
                                      cyclist_index=int(d.cyclist_index))
                    for d in detections])


def msg_to_detections(msg: WheelDetectionArray) -> list[WheelDetection]:
    return [WheelDetection(d.x_min, d.y_min, d.x_max, d.y_max, d.score, d.wheel, d.cyclist_index)
            for d in msg.detections]


# --- wheel ellipses -------------------------------------------------------------------------

def ellipses_to_msg(header: Header, ellipses: Iterable[WheelEllipse]) -> WheelEllipseArray:
    return WheelEllipseArray(
        header=header,
        ellipses=[WheelEllipseMsg(center_x=float(e.ellipse.center_x),
                                  center_y=float(e.ellipse.center_y),
                                  semi_major=float(e.ellipse.semi_major),
                                  semi_minor=float(e.ellipse.semi_minor),
                                  angle=float(e.ellipse.angle), support=float(e.support),
                                  residual=float(e.residual),
                                  detection_index=int(e.detection_index), wheel=int(e.wheel),
                                  cyclist_index=int(e.cyclist_index))
                  for e in ellipses])


def msg_to_ellipses(msg: WheelEllipseArray) -> list[WheelEllipse]:
    # Ellipse() normalises axes and angle, so a message with a > b swapped still reads right.
    return [WheelEllipse(Ellipse(e.center_x, e.center_y, e.semi_major, e.semi_minor, e.angle),
                         e.support, e.residual, e.detection_index, e.wheel, e.cyclist_index)
            for e in msg.ellipses]


# --- cyclist states -------------------------------------------------------------------------

def states_to_msg(header: Header, states: Iterable[CyclistState]) -> CyclistStateArray:
    out = []
    for s in states:
        cov = np.asarray(s.covariance, dtype=float).reshape(4, 4)
        out.append(CyclistStateMsg(
            id=s.id, position=Point(x=float(s.x), y=float(s.y), z=float(s.z)),
            velocity=Vector3(x=float(s.vx), y=float(s.vy), z=0.0), heading=float(s.heading),
            speed=float(s.speed), covariance=cov.ravel().tolist(), confidence=float(s.confidence)))
    return CyclistStateArray(header=header, states=out)


def msg_to_states(msg: CyclistStateArray) -> list[CyclistState]:
    return [CyclistState(id=s.id, x=s.position.x, y=s.position.y, vx=s.velocity.x,
                         vy=s.velocity.y, heading=s.heading, speed=s.speed,
                         covariance=np.asarray(s.covariance, dtype=float).reshape(4, 4),
                         confidence=s.confidence, z=s.position.z)
            for s in msg.states]


# --- collision warnings ---------------------------------------------------------------------

def warnings_to_msg(header: Header, warnings: Sequence[CollisionWarning]) -> CollisionWarningArray:
    out = []
    for w in warnings:
        path = np.asarray(w.predicted_path, dtype=float).reshape(-1, 2)
        out.append(CollisionWarningMsg(
            cyclist_id=w.cyclist_id, level=int(w.level), probability=float(w.probability),
            time_to_collision=float(w.time_to_collision), distance=float(w.distance),
            predicted_path=[Point(x=float(x), y=float(y), z=0.0) for x, y in path],
            path_dt=float(w.path_dt)))
    max_level = max((int(w.level) for w in warnings), default=LEVEL_NONE)
    return CollisionWarningArray(header=header, max_level=max_level, warnings=out)


def msg_to_warnings(msg: CollisionWarningArray) -> list[CollisionWarning]:
    return [CollisionWarning(cyclist_id=w.cyclist_id, level=w.level, probability=w.probability,
                             time_to_collision=w.time_to_collision, distance=w.distance,
                             predicted_path=np.array([[p.x, p.y] for p in w.predicted_path],
                                                     dtype=float).reshape(-1, 2),
                             path_dt=w.path_dt)
            for w in msg.warnings]


# --- camera and vehicle ---------------------------------------------------------------------

def camera_to_camera_info(camera: CameraModel, header: Header) -> CameraInfo:
    k = camera.intrinsic_matrix
    p = np.hstack([k, np.zeros((3, 1))])
    return CameraInfo(header=header, width=int(camera.width), height=int(camera.height),
                      distortion_model='plumb_bob', d=[0.0] * 5, k=k.ravel().tolist(),
                      r=np.eye(3).ravel().tolist(), p=p.ravel().tolist())


def camera_info_to_camera(msg: CameraInfo, *, x: float, y: float, z: float, yaw: float,
                          pitch: float, roll: float) -> CameraModel:
    """CameraModel from CameraInfo (rectified: uses P when set, else K) and a mounting.

    Raises ValueError naming the field when the CameraInfo is unusable.
    """
    if msg.width == 0 or msg.height == 0:
        raise ValueError(f'CameraInfo has no image size ({msg.width}x{msg.height})')
    p = np.asarray(msg.p, dtype=float).reshape(3, 4)
    k = np.asarray(msg.k, dtype=float).reshape(3, 3)
    src, fx, fy, cx, cy = ('p', p[0, 0], p[1, 1], p[0, 2], p[1, 2])
    if not (fx > 0 and fy > 0):
        src, fx, fy, cx, cy = ('k', k[0, 0], k[1, 1], k[0, 2], k[1, 2])
    if not (fx > 0 and fy > 0 and math.isfinite(cx) and math.isfinite(cy)):
        raise ValueError(f'CameraInfo has no focal length (k and p are zero or invalid)')
    return CameraModel(width=int(msg.width), height=int(msg.height), fx=float(fx), fy=float(fy),
                       cx=float(cx), cy=float(cy), x=x, y=y, z=z, yaw=yaw, pitch=pitch, roll=roll)


def ego_motion_to_odometry(header: Header, speed: float, yaw_rate: float,
                           x: float = 0.0, y: float = 0.0, yaw: float = 0.0) -> Odometry:
    """Odometry with the pose in an 'odom' frame and the twist in base_link (REP-105)."""
    msg = Odometry(header=Header(stamp=header.stamp, frame_id='odom'), child_frame_id=BASE_FRAME)
    msg.pose.pose.position.x = float(x)
    msg.pose.pose.position.y = float(y)
    msg.pose.pose.orientation.z = math.sin(yaw / 2.0)
    msg.pose.pose.orientation.w = math.cos(yaw / 2.0)
    msg.twist.twist.linear.x = float(speed)
    msg.twist.twist.angular.z = float(yaw_rate)
    return msg


def odometry_to_ego_motion(msg: Odometry) -> tuple[float, float]:
    """(forward speed m/s, yaw rate rad/s) from an Odometry twist in base_link."""
    return float(msg.twist.twist.linear.x), float(msg.twist.twist.angular.z)
