"""Drawing the pipeline's results over camera frames (the debug image, evaluation overlays) and
on a top view of the road round the car (the collision evaluation's videos).

ROS-free: images are numpy BGR arrays, results are core dataclasses. Every function draws on a
copy or on a canvas the caller owns; colours are BGR. Ellipses are drawn with cv2's sub-pixel
shift so small wheels keep their shape.
"""
from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Mapping, Sequence

import cv2
import numpy as np

from cyclist_state_ros.core.camera import CameraModel
from cyclist_state_ros.core.ego import EgoVehicle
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
# Top view: the ground truth (white, hollow), the car, the grid.
TRUTH_COLOR = (255, 255, 255)
WHEEL_POINT_COLOR = (230, 160, 60)  # light blue: a wheel's measured ground point
EGO_COLOR = (150, 150, 150)
EGO_FUTURE_COLOR = (110, 110, 110)
GRID_COLOR = (70, 70, 70)
GRID_TEXT_COLOR = (120, 120, 120)
TOP_VIEW_BACKGROUND = (35, 35, 35)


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


def _clip_for_cv2(uv: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """(N, 2) pixels clipped to a few canvas sizes (width, height) around the canvas, so that
    cv2's int coordinates cannot overflow."""
    size_ = np.array(size, dtype=float)
    return np.clip(uv, -4.0 * size_, 5.0 * size_)


def _polyline(canvas: np.ndarray, uv: np.ndarray, color: tuple[int, int, int], thickness: int,
              closed: bool = False) -> None:
    """Anti-aliased sub-pixel polyline through (N, 2) pixels."""
    cv2.polylines(canvas, [np.round(uv * (1 << _SHIFT)).astype(np.int32)], closed, color,
                  thickness, cv2.LINE_AA, _SHIFT)


def project_ground_points(camera: CameraModel, xy: np.ndarray) -> np.ndarray:
    """(N, 2) base_link road points -> (M, 2) pixels of those at least MIN_DEPTH_M in front of
    the camera, clipped to a few image sizes around it (safe for cv2's int coordinates)."""
    xy = np.asarray(xy, dtype=float).reshape(-1, 2)
    points = np.column_stack([xy, np.zeros(len(xy))])
    points = points[camera.base_to_optical(points)[:, 2] >= MIN_DEPTH_M] if len(xy) else points
    if len(points) == 0:
        return np.zeros((0, 2))
    uv, _ = camera.project(points)
    return _clip_for_cv2(uv, (camera.width, camera.height))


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
                _polyline(canvas, path, color, thickness + (level >= LEVEL_WARNING))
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


@dataclass(frozen=True)
class TopView:
    """A top view of the road round the car: base_link x (forward) up, y (left) to the left."""

    ahead_m: float = 60.0
    behind_m: float = 10.0
    side_m: float = 20.0
    px_per_m: float = 10.0
    grid_m: float = 10.0

    def __post_init__(self) -> None:
        for name in ('ahead_m', 'behind_m', 'side_m', 'px_per_m', 'grid_m'):
            if not getattr(self, name) > 0:
                raise ValueError(f'TopView.{name} must be > 0, got {getattr(self, name)}')

    @property
    def size(self) -> tuple[int, int]:
        """(width, height) px, both even (what MP4 encoders want)."""
        def even(metres: float) -> int:
            return 2 * int(math.ceil(metres * self.px_per_m / 2))
        return even(2 * self.side_m), even(self.ahead_m + self.behind_m)

    def to_pixels(self, xy: np.ndarray) -> np.ndarray:
        """(N, 2) base_link x, y (m) -> (N, 2) u, v (px), clipped to a few view sizes around it
        (safe for cv2's int coordinates)."""
        xy = np.asarray(xy, dtype=float).reshape(-1, 2)
        uv = np.column_stack([(self.side_m - xy[:, 1]) * self.px_per_m,
                              (self.ahead_m - xy[:, 0]) * self.px_per_m])
        return _clip_for_cv2(uv, self.size)


def _covariance_outline(xy: np.ndarray, cov: np.ndarray, n_sigma: float = 2.0,
                        n: int = 24) -> np.ndarray:
    """(n, 2) points of the n_sigma contour of a 2x2 position covariance round xy."""
    evals, evecs = np.linalg.eigh(0.5 * (cov + cov.T))
    t = np.linspace(0.0, 2.0 * math.pi, n, endpoint=False)
    circle = np.column_stack([np.cos(t), np.sin(t)]) * (n_sigma * np.sqrt(np.maximum(evals, 0.0)))
    return xy + circle @ evecs.T


def draw_top_view(view: TopView, ego: EgoVehicle, states: Sequence[CyclistState],
                  warnings: Sequence[CollisionWarning], truth: Sequence[CyclistState] = (),
                  contact_in_s: Mapping[str, float] | None = None, title: str = '',
                  margin_m: float = 0.0, ego_future: np.ndarray | None = None,
                  wheel_points: np.ndarray | None = None) -> np.ndarray:
    """The collision stage from above: the car (its footprint, and grown by margin_m as the
    predictor checks it; outlined where it will be at the ego_future poses, (K, 3) x, y, yaw),
    the frame's wheel ground points ((N, 2), the tracker's measurements) as small crosses,
    every track in its warning level's colour (dot, 2-sigma position ellipse, predicted path,
    label) and the ground truth in white (ring and 1 s of motion; contact_in_s: true cyclist id
    -> seconds to its first contact, labelled). A new canvas."""
    width, height = view.size
    canvas = np.full((height, width, 3), TOP_VIEW_BACKGROUND, np.uint8)
    ppm = view.px_per_m
    for x in np.arange(-math.floor(view.behind_m / view.grid_m) * view.grid_m,
                       view.ahead_m + 1e-9, view.grid_m):
        v = int(round((view.ahead_m - x) * ppm))
        cv2.line(canvas, (0, v), (width - 1, v), GRID_COLOR, 1)
        if x > 0:
            cv2.putText(canvas, f'{x:.0f} m', (3, v - 3), cv2.FONT_HERSHEY_SIMPLEX, 0.35,
                        GRID_TEXT_COLOR, 1, cv2.LINE_AA)
    for y in np.arange(-math.floor(view.side_m / view.grid_m) * view.grid_m, view.side_m + 1e-9,
                       view.grid_m):
        u = int(round((view.side_m - y) * ppm))
        cv2.line(canvas, (u, 0), (u, height - 1), GRID_COLOR, 1)
    x0, x1, half = -ego.rear_overhang, ego.x_front, ego.width / 2
    corners = np.array([[x0, -half], [x1, -half], [x1, half], [x0, half]])
    cv2.fillPoly(canvas, [np.round(view.to_pixels(corners)).astype(np.int32)], EGO_COLOR)
    grown = corners + margin_m * np.sign(corners - [0.5 * (x0 + x1), 0.0])
    if margin_m > 0:
        _polyline(canvas, view.to_pixels(grown), EGO_COLOR, 1, closed=True)
    for x, y, yaw in np.asarray(ego_future if ego_future is not None else np.zeros((0, 3))):
        c, s_ = math.cos(yaw), math.sin(yaw)
        moved = grown @ np.array([[c, s_], [-s_, c]]) + [x, y]
        _polyline(canvas, view.to_pixels(moved), EGO_FUTURE_COLOR, 1, closed=True)
    points = np.zeros((0, 2)) if wheel_points is None else np.asarray(wheel_points, float)
    for u, v in view.to_pixels(points.reshape(-1, 2)):
        cv2.drawMarker(canvas, (int(round(u)), int(round(v))), WHEEL_POINT_COLOR,
                       cv2.MARKER_CROSS, 7, 1)
    for c in truth:
        (u, v), = view.to_pixels([[c.x, c.y]])
        radius = max(2, int(round(0.5 * ppm)))
        cv2.circle(canvas, (int(round(u)), int(round(v))), radius, TRUTH_COLOR, 1, cv2.LINE_AA)
        ahead = [[c.x, c.y], [c.x + c.speed * math.cos(c.heading),
                              c.y + c.speed * math.sin(c.heading)]]
        _polyline(canvas, view.to_pixels(ahead), TRUTH_COLOR, 1)
        if contact_in_s and c.id in contact_in_s:
            t_col = contact_in_s[c.id]
            text = f'contact in {t_col:.1f}s' if t_col >= 0 else 'contact'
            draw_label(canvas, text, u + radius + 2, v + 14, TRUTH_COLOR, 0.35)
    by_id = {w.cyclist_id: w for w in warnings}
    for state in states:
        warning = by_id.get(state.id)
        level = warning.level if warning is not None else LEVEL_NONE
        color = LEVEL_COLORS[level]
        xy = np.array([state.x, state.y])
        if warning is not None and len(warning.predicted_path) >= 2:
            _polyline(canvas, view.to_pixels(warning.predicted_path), color,
                      1 + (level >= LEVEL_WARNING))
        cov = np.asarray(state.covariance, dtype=float)
        if cov.shape == (4, 4) and np.all(np.isfinite(cov[:2, :2])):
            _polyline(canvas, view.to_pixels(_covariance_outline(xy, cov[:2, :2])), color, 1,
                      closed=True)
        (u, v), = view.to_pixels(xy)
        cv2.circle(canvas, (int(round(u)), int(round(v))), 3, color, -1, cv2.LINE_AA)
        text = warning_text(state.id, warning)
        if warning is not None and warning.level > LEVEL_NONE:
            text += f' p{warning.probability:.2f}'
        draw_label(canvas, text, u + 6, v - 4, color, 0.35)
    top = max((w.level for w in warnings), default=LEVEL_NONE)
    banner = LEVEL_NAMES[top] if top > LEVEL_NONE else 'no warning'
    draw_label(canvas, f'{title}  {banner}' if title else banner, 4, 4, LEVEL_COLORS[top], 0.4)
    draw_label(canvas, 'tracks: dot, 2-sd ellipse, path in the level colour', 4, height - 18,
               TRUTH_COLOR, 0.3)
    draw_label(canvas, 'white: truth   blue +: wheels measured   grey: the car each second ahead',
               4, height - 4, TRUTH_COLOR, 0.3)
    if top == LEVEL_CRITICAL:
        cv2.rectangle(canvas, (0, 0), (width - 1, height - 1), LEVEL_COLORS[LEVEL_CRITICAL], 3)
    return canvas
