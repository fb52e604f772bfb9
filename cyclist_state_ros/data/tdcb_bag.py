"""Pack one TDCB-layout sequence (real or synthetic) into a rosbag2 folder with MCAP storage.

Topics: /camera/image_raw (bgr8), /camera/camera_info (per frame, from the camera JSON),
/vehicle/odometry (when the ground truth knows the ego motion), and where ground truth exists:
/ground_truth/label_data (the frame's labelData JSON, verbatim, std_msgs/String),
/ground_truth/wheels, /ground_truth/ellipses, /ground_truth/states, /ground_truth/collisions.
Stamps come from the frame counter: t = t0 + frame / fps, with t0 the recording's start when the
sequence id is a TDCB date (2014-12-04_082614), else 0.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from datetime import datetime, timezone
import json
import math
from pathlib import Path
from typing import Callable

import numpy as np

from cyclist_state_ros.core.camera import rescale_pixel_coords
from cyclist_state_ros.core.types import (CollisionWarning, CyclistState, Ellipse,
                                          LEVEL_CRITICAL, LEVEL_NONE, WheelDetection,
                                          WheelEllipse)
from cyclist_state_ros.core.ellipse import ellipse_bounding_box
from cyclist_state_ros.data import tdcb
from cyclist_state_ros.data.groundtruth import (FrameTruth, SequenceTruth, ground_truth_path,
                                                read_ground_truth)

IMAGE_TOPIC = '/camera/image_raw'
CAMERA_INFO_TOPIC = '/camera/camera_info'
ODOMETRY_TOPIC = '/vehicle/odometry'
GT_LABELS_TOPIC = '/ground_truth/label_data'
GT_WHEELS_TOPIC = '/ground_truth/wheels'
GT_ELLIPSES_TOPIC = '/ground_truth/ellipses'
GT_STATES_TOPIC = '/ground_truth/states'
GT_COLLISIONS_TOPIC = '/ground_truth/collisions'


@dataclass
class ConversionReport:
    bag: Path
    frames: int = 0
    messages: dict[str, int] = field(default_factory=dict)
    interrupted: bool = False


def sequence_start_ns(sequence: str) -> int:
    """Epoch of a TDCB recording id such as 2014-12-04_082614 (taken as UTC); 0 otherwise."""
    try:
        start = datetime.strptime(sequence, '%Y-%m-%d_%H%M%S').replace(tzinfo=timezone.utc)
    except ValueError:
        return 0
    return int(start.timestamp()) * 1_000_000_000


def frame_stamp_ns(sequence: str, frame: int, fps: float) -> int:
    return sequence_start_ns(sequence) + round(frame * 1e9 / fps)


def scale_ellipse(ellipse: Ellipse, s: float) -> Ellipse:
    """The ellipse in an image resampled by factor s (pixel centres stay pixel centres)."""
    cx, cy = rescale_pixel_coords([ellipse.center_x, ellipse.center_y], s, s)
    return Ellipse(float(cx), float(cy), ellipse.semi_major * s, ellipse.semi_minor * s,
                   ellipse.angle)


def truth_wheels(frame: FrameTruth, scale: float) -> tuple[list[WheelDetection],
                                                           list[WheelEllipse]]:
    """Ground-truth wheels as detector boxes (tight ellipse boxes) and fitted ellipses."""
    cyclist_index = {c.trackid: i for i, c in enumerate(frame.cyclists)}
    detections, ellipses = [], []
    for w in frame.wheels:
        e = scale_ellipse(w.ellipse, scale)
        x0, y0, x1, y1 = ellipse_bounding_box(e)
        index = cyclist_index.get(w.trackid, -1)
        detections.append(WheelDetection(x0, y0, x1, y1, float(w.visible_fraction), w.wheel, index))
        ellipses.append(WheelEllipse(e, float(w.visible_fraction), 0.0, len(detections) - 1,
                                     w.wheel, index))
    return detections, ellipses


def truth_states(frame: FrameTruth) -> list[CyclistState]:
    return [CyclistState(id=c.trackid, x=c.x, y=c.y, vx=c.vx, vy=c.vy, heading=c.heading,
                         speed=c.speed, covariance=np.zeros((4, 4)), confidence=1.0)
            for c in frame.cyclists]


def truth_collisions(truth: SequenceTruth, frame: FrameTruth) -> list[CollisionWarning]:
    """Per cyclist: CRITICAL with the true time to contact until it happens, NONE otherwise."""
    out = []
    for c in frame.cyclists:
        col = truth.collision_for(c.trackid)
        if col is not None and col.collides and col.time is not None and col.time >= frame.time:
            out.append(CollisionWarning(c.trackid, LEVEL_CRITICAL, 1.0, col.time - frame.time,
                                        math.hypot(c.x, c.y)))
        else:
            out.append(CollisionWarning(c.trackid, LEVEL_NONE, 0.0, math.inf,
                                        math.hypot(c.x, c.y)))
    return out


def convert_sequence(root: Path, split: str, sequence: str, out: Path, fps: float,
                     scale: float = 1.0, overwrite: bool = False,
                     on_frame: Callable[[int, int], None] | None = None) -> ConversionReport:
    """Write the bag; on Ctrl-C the bag is closed with the frames written so far."""
    import cv2
    from std_msgs.msg import String

    from cyclist_state_ros import conversions
    from cyclist_state_ros.data.bag import BagWriter
    from cyclist_state_ros.nodes.common import array_to_image_msg

    if not fps > 0:
        raise ValueError(f'--fps must be > 0, got {fps}')
    if not 0 < scale <= 4:
        raise ValueError(f'--scale must be in (0, 4], got {scale}')
    root = Path(root)
    if not root.is_dir():
        raise FileNotFoundError(f'{root}: TDCB root folder not found')
    frames = tdcb.list_frames(root, split, sequence)
    gt_file = ground_truth_path(root, split, sequence)
    truth = read_ground_truth(gt_file) if gt_file.is_file() else None
    truth_by_frame = {f.frame: f for f in truth.frames} if truth else {}
    if truth is not None and abs(truth.fps - fps) > 1e-6:
        raise ValueError(f'{gt_file}: sequence was rendered at {truth.fps} fps, not --fps {fps}')

    report = ConversionReport(bag=Path(out))
    with BagWriter(out, overwrite=overwrite) as bag:
        try:
            for i, frame in enumerate(frames):
                stamp = frame_stamp_ns(sequence, frame, fps)
                header = conversions.make_header(stamp, conversions.CAMERA_FRAME)
                image = tdcb.read_image(tdcb.tdcb_path(root, 'leftImg8bit', split, sequence, frame))
                height, width = image.shape[:2]
                camera_file = tdcb.tdcb_path(root, 'camera', split, sequence, frame)
                camera = tdcb.read_camera(camera_file, width, height)
                if scale != 1.0:
                    size = (round(width * scale), round(height * scale))
                    image = cv2.resize(image, size, interpolation=cv2.INTER_AREA)
                    camera = camera.scaled(*size)
                bag.write(IMAGE_TOPIC, array_to_image_msg(image, header, 'bgr8'), stamp)
                bag.write(CAMERA_INFO_TOPIC, conversions.camera_to_camera_info(camera, header),
                          stamp)
                label_file = tdcb.tdcb_path(root, 'labelData', split, sequence, frame)
                if label_file.is_file():
                    label = tdcb.read_label_file(label_file)  # validates before packing
                    bag.write(GT_LABELS_TOPIC, String(data=json.dumps(label.to_dict())), stamp)
                frame_truth = truth_by_frame.get(frame)
                if frame_truth is not None:
                    _write_frame_truth(bag, truth, frame_truth, header, width, height, scale,
                                       stamp)
                report.frames += 1
                if on_frame is not None:
                    on_frame(i + 1, len(frames))
        except KeyboardInterrupt:
            report.interrupted = True
        report.messages = bag.counts
    return report


def _write_frame_truth(bag, truth: SequenceTruth, frame: FrameTruth, header, width: int,
                       height: int, scale: float, stamp: int) -> None:
    from cyclist_state_ros import conversions
    base = conversions.base_header(header)
    bag.write(ODOMETRY_TOPIC, conversions.ego_motion_to_odometry(
        header, frame.ego.speed, frame.ego.yaw_rate, frame.ego.x, frame.ego.y, frame.ego.yaw),
        stamp)
    detections, ellipses = truth_wheels(frame, scale)
    bag.write(GT_WHEELS_TOPIC, conversions.detections_to_msg(
        header, round(width * scale), round(height * scale), detections), stamp)
    bag.write(GT_ELLIPSES_TOPIC, conversions.ellipses_to_msg(header, ellipses), stamp)
    bag.write(GT_STATES_TOPIC, conversions.states_to_msg(base, truth_states(frame)), stamp)
    bag.write(GT_COLLISIONS_TOPIC, conversions.warnings_to_msg(
        base, truth_collisions(truth, frame)), stamp)
