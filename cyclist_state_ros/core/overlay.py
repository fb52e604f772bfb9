"""Drawing the pipeline's results over camera frames (the debug image, evaluation overlays).

ROS-free: images are numpy BGR arrays, results are core dataclasses. Every function draws on a
copy or on a canvas the caller owns; colours are BGR. Ellipses are drawn with cv2's sub-pixel
shift so small wheels keep their shape.
"""
from __future__ import annotations

import math
from typing import Sequence

import cv2
import numpy as np

from cyclist_state_ros.core.camera import CameraModel
from cyclist_state_ros.core.types import (LEVEL_CAUTION, LEVEL_CRITICAL, LEVEL_NAMES, LEVEL_NONE,
                                          LEVEL_WARNING, CollisionWarning, CyclistState, Ellipse,
                                          WheelDetection, WheelEllipse)

LEVEL_COLORS = {LEVEL_NONE: (0, 200, 0), LEVEL_CAUTION: (0, 220, 255),
                LEVEL_WARNING: (0, 140, 255), LEVEL_CRITICAL: (0, 0, 255)}
BOX_COLOR = (160, 160, 160)
ELLIPSE_COLOR = (255, 255, 0)
BOX_ELLIPSE_COLOR = (255, 0, 255)  # magenta: a box's inscribed ellipse (no edge backs it)
_SHIFT = 4  # cv2 fixed-point bits: coordinates in 1/16 px
# Path points nearer the camera plane than this project arbitrarily far off the image.
MIN_DEPTH_M = 0.5


def to_bgr_canvas(image: np.ndarray) -> np.ndarray:
    """A BGR copy of an (H, W) mono or (H, W, 3) BGR image to draw on."""
    if image.ndim == 2:
        return cv2.cvtColor(image, cv2.COLOR_GRAY2BGR)
    if image.ndim == 3 and image.shape[2] == 3:
        return image.copy()
    raise ValueError(f'overlay needs an (H, W) or (H, W, 3) image, got shape {image.shape}')


def line_thickness(canvas: np.ndarray) -> int:
    """1 px at 1024 px width, growing with the frame so lines stay visible when scaled down."""
    return max(1, int(round(canvas.shape[1] / 1024)))


def draw_ellipse(canvas: np.ndarray, ellipse: Ellipse, color: tuple[int, int, int],
                 thickness: int = 1) -> None:
    s = 1 << _SHIFT
    cv2.ellipse(canvas, (int(round(ellipse.center_x * s)), int(round(ellipse.center_y * s))),
                (int(round(ellipse.semi_major * s)), int(round(ellipse.semi_minor * s))),
                math.degrees(ellipse.angle), 0, 360, color, thickness, cv2.LINE_AA, _SHIFT)


def draw_box(canvas: np.ndarray, box: WheelDetection, color: tuple[int, int, int],
             thickness: int = 1) -> None:
    cv2.rectangle(canvas, (int(round(box.x_min)), int(round(box.y_min))),
                  (int(round(box.x_max)), int(round(box.y_max))), color, thickness)


def draw_label(canvas: np.ndarray, text: str, x: float, y: float,
               color: tuple[int, int, int], scale: float = 0.45) -> None:
    """Text with a dark backing box whose bottom-left corner is at (x, y), kept inside the frame."""
    scale *= max(1.0, canvas.shape[1] / 1024)
    thickness = line_thickness(canvas)
    (w, h), base = cv2.getTextSize(text, cv2.FONT_HERSHEY_SIMPLEX, scale, thickness)
    x0 = int(min(max(x, 0), max(canvas.shape[1] - w - 2, 0)))
    y0 = int(min(max(y, h + 2), canvas.shape[0] - base - 1))
    cv2.rectangle(canvas, (x0 - 1, y0 - h - 2), (x0 + w + 1, y0 + base), (0, 0, 0), -1)
    cv2.putText(canvas, text, (x0, y0), cv2.FONT_HERSHEY_SIMPLEX, scale, color, thickness,
                cv2.LINE_AA)


def draw_wheels(image: np.ndarray, boxes: Sequence[WheelDetection],
                ellipses: Sequence[WheelEllipse]) -> np.ndarray:
    """Wheel boxes (grey) and their fitted ellipses (cyan; a box's inscribed one, support 0,
    magenta) over a copy of the image."""
    canvas = to_bgr_canvas(image)
    thickness = line_thickness(canvas)
    for box in boxes:
        draw_box(canvas, box, BOX_COLOR, thickness)
    for fitted in ellipses:
        draw_ellipse(canvas, fitted.ellipse,
                     BOX_ELLIPSE_COLOR if fitted.from_box else ELLIPSE_COLOR, thickness)
    return canvas


def project_ground_points(camera: CameraModel, xy: np.ndarray) -> np.ndarray:
    """(N, 2) base_link road points -> (M, 2) pixels of those at least MIN_DEPTH_M in front of
    the camera, clipped to a few image sizes around it (safe for cv2's int coordinates)."""
    xy = np.asarray(xy, dtype=float).reshape(-1, 2)
    points = np.column_stack([xy, np.zeros(len(xy))])
    points = points[camera.base_to_optical(points)[:, 2] >= MIN_DEPTH_M] if len(xy) else points
    if len(points) == 0:
        return np.zeros((0, 2))
    uv, _ = camera.project(points)
    size = np.array([camera.width, camera.height], dtype=float)
    return np.clip(uv, -4.0 * size, 5.0 * size)


def warning_text(state_id: str, warning: CollisionWarning | None) -> str:
    if warning is None:
        return state_id
    text = f'{state_id} {LEVEL_NAMES[warning.level]}'
    if math.isfinite(warning.time_to_collision):
        text += f' TTC {warning.time_to_collision:.1f}s'
    if math.isfinite(warning.distance):
        text += f' {warning.distance:.0f}m'
    return text


def draw_collision_overlay(image: np.ndarray, boxes: Sequence[WheelDetection],
                           ellipses: Sequence[WheelEllipse], states: Sequence[CyclistState],
                           warnings: Sequence[CollisionWarning],
                           camera: CameraModel | None) -> np.ndarray:
    """The debug image: wheels, each cyclist's predicted path and label in its warning level's
    colour, and a banner with the highest level.

    Without a camera model (no CameraInfo yet) paths and labels cannot be placed in the image;
    the cyclists are then listed under the banner instead.
    """
    canvas = draw_wheels(image, boxes, ellipses)
    thickness = line_thickness(canvas)
    by_id = {w.cyclist_id: w for w in warnings}
    listed: list[tuple[str, int]] = []
    for state in states:
        warning = by_id.get(state.id)
        level = warning.level if warning is not None else LEVEL_NONE
        color = LEVEL_COLORS[level]
        text = warning_text(state.id, warning)
        if camera is None:
            listed.append((text, level))
            continue
        if warning is not None and len(warning.predicted_path):
            path = project_ground_points(camera, warning.predicted_path)
            if len(path) >= 2:
                cv2.polylines(canvas, [np.round(path * (1 << _SHIFT)).astype(np.int32)], False,
                              color, thickness + (level >= LEVEL_WARNING), cv2.LINE_AA, _SHIFT)
        foot = project_ground_points(camera, [[state.x, state.y]])
        if len(foot) == 0:
            listed.append((text, level))  # behind the camera: only the list can show it
            continue
        u, v = foot[0]
        cv2.circle(canvas, (int(round(u)), int(round(v))), 3 * thickness, color, -1)
        draw_label(canvas, text, u - 20 * thickness, v - 60 * thickness, color)
    top = max((w.level for w in warnings), default=LEVEL_NONE)
    banner = LEVEL_NAMES[top] if top > LEVEL_NONE else 'no warning'
    count = f'{len(states)} cyclist' + ('' if len(states) == 1 else 's')
    draw_label(canvas, f'{banner}  ({count})', 4, 4, LEVEL_COLORS[top], 0.6)
    if camera is None:
        draw_label(canvas, 'no CameraInfo yet: paths not drawn', 4, 28 * thickness,
                   LEVEL_COLORS[LEVEL_CAUTION])
    for k, (text, level) in enumerate(listed):
        draw_label(canvas, text, 4, (52 + 22 * k) * thickness, LEVEL_COLORS[level])
    if top == LEVEL_CRITICAL:
        cv2.rectangle(canvas, (0, 0), (canvas.shape[1] - 1, canvas.shape[0] - 1),
                      LEVEL_COLORS[LEVEL_CRITICAL], 4 * thickness)
    return canvas

