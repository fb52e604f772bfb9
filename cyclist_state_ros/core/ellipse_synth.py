"""Synthetic wheel images with an exactly known tyre ellipse, for tests and the benchmark.

A wheel is drawn as the seen-in-perspective (affine) image of a bicycle wheel: dark tyre ring
(outer contour = the ground-truth ellipse), metal rim ring, spokes, hub, then the things that make
wheels hard: a frame tube or leg crossing the rim, horizontal motion blur, sensor noise, and a
cluttered background. Rendering is 4x supersampled then area-averaged, so edges are anti-aliased
and the ellipse is exact to a small fraction of a pixel.
"""
from __future__ import annotations

from dataclasses import dataclass
import math

import cv2
import numpy as np

from cyclist_state_ros.core.camera import rescale_pixel_coords
from cyclist_state_ros.core.ellipse import ellipse_bounding_box
from cyclist_state_ros.core.types import Ellipse

_SS = 4  # supersampling factor


@dataclass
class SyntheticWheel:
    image: np.ndarray                          # bgr8
    ellipse: Ellipse                           # tyre outer contour, image pixels
    box: tuple[float, float, float, float]     # a detector-like box around it (margin + jitter)


def _fill_ellipse(canvas: np.ndarray, ellipse: Ellipse, inset: float, color) -> None:
    """Fills the ellipse shrunk by `inset` px on both axes (a tyre is a torus: seen edge-on its
    ring keeps about its cross-section's width instead of thinning with the minor axis)."""
    shift = 4
    f = (1 << shift) * _SS
    semi_minor = ellipse.semi_minor - inset
    if semi_minor <= 0.0:
        return
    # Output pixel i is the mean of canvas pixels [i SS, (i + 1) SS): its centre there is
    # (i + 0.5) SS - 0.5, not i SS (which drew every shape (SS - 1) / (2 SS) px up and left).
    cx, cy = rescale_pixel_coords([ellipse.center_x, ellipse.center_y], _SS, _SS)
    center = (int(round(cx * (1 << shift))), int(round(cy * (1 << shift))))
    axes = (int(round((ellipse.semi_major - inset) * f)), int(round(semi_minor * f)))
    cv2.ellipse(canvas, center, axes, math.degrees(ellipse.angle), 0, 360, color, -1,
                cv2.LINE_AA, shift)


def _background(rng: np.random.Generator, h: int, w: int) -> np.ndarray:
    base = rng.uniform(60, 200)
    gy, gx = np.mgrid[0:h, 0:w].astype(np.float32)
    img = base + rng.uniform(-40, 40) * gx / w + rng.uniform(-40, 40) * gy / h
    img = np.repeat(img[:, :, None], 3, axis=2) + rng.uniform(-20, 20, size=3)
    # Clutter: a few random rectangles and lines (buildings, lane marks, poles).
    for _ in range(int(rng.integers(2, 6))):
        x0, y0 = int(rng.integers(0, w)), int(rng.integers(0, h))
        x1, y1 = int(rng.integers(0, w)), int(rng.integers(0, h))
        color = tuple(float(c) for c in rng.uniform(30, 230, size=3))
        if rng.random() < 0.5:
            cv2.rectangle(img, (x0, y0), (x1, y1), color, -1)
        else:
            cv2.line(img, (x0, y0), (x1, y1), color, int(rng.integers(1, 4)))
    return img


def render_wheel(rng: np.random.Generator, size: int = 96, axis_ratio: float | None = None,
                 blur_px: float | None = None, occluder: bool | None = None,
                 noise_sigma: float | None = None, box_jitter: float = 0.08,
                 box_margin: float = 0.06) -> SyntheticWheel:
    """One wheel in an image of about 2 x size px; size = the ellipse's major axis (px).

    Unspecified nuisances are drawn at random: axis ratio 0.1-1 (edge-on wheels upright), blur
    0-6 px, a crossing bar with probability 0.6, noise sigma 2-8 gray levels.
    """
    axis_ratio = float(rng.uniform(0.1, 1.0)) if axis_ratio is None else axis_ratio
    # Horizontal motion blur comes from lateral motion, which an edge-on wheel (moving along
    # the line of sight) hardly has: blur scales with the axis ratio (~ sine of the view angle).
    blur_px = float(rng.uniform(0.0, 0.06)) * size * axis_ratio if blur_px is None else blur_px
    occluder = bool(rng.random() < 0.6) if occluder is None else occluder
    noise_sigma = float(rng.uniform(2.0, 8.0)) if noise_sigma is None else noise_sigma
    a = size / 2.0
    b = a * axis_ratio
    # Wheels are seen from the side to edge-on: the major axis is near vertical.
    angle = math.pi / 2 + float(rng.uniform(-0.35, 0.35))
    h = w = int(round(2.0 * size))
    cx = w / 2 + float(rng.uniform(-0.1, 0.1)) * size
    cy = h / 2 + float(rng.uniform(-0.1, 0.1)) * size
    tyre = Ellipse(cx, cy, a, b, angle)
    big = cv2.resize(_background(rng, h, w), (w * _SS, h * _SS), interpolation=cv2.INTER_NEAREST)
    tyre_color = tuple(float(c) for c in rng.uniform(10, 50, size=1).repeat(3))
    rim_color = tuple(float(c) for c in rng.uniform(140, 230, size=1).repeat(3))
    inner_color = tuple(float(c) for c in rng.uniform(40, 200, size=3))
    tyre_thickness = float(rng.uniform(0.08, 0.14))
    _fill_ellipse(big, tyre, 0.0, tyre_color)
    _fill_ellipse(big, tyre, tyre_thickness * a, rim_color)
    _fill_ellipse(big, tyre, (tyre_thickness + 0.04) * a, inner_color)
    # Spokes: lines from hub to rim in the wheel plane, mapped by the ellipse's affine frame.
    ca, sa = math.cos(angle), math.sin(angle)
    inset = (tyre_thickness + 0.04) * a
    for k in range(int(rng.integers(8, 20))):
        t = 2 * math.pi * k / 16 + float(rng.uniform(0, 0.2))
        ux, uy = (a - inset) * math.cos(t), max(b - inset, 0.0) * math.sin(t)
        px, py = cx + ca * ux - sa * uy, cy + sa * ux + ca * uy
        hub_px, end_px = rescale_pixel_coords([[cx, cy], [px, py]], _SS, _SS).round().astype(int)
        cv2.line(big, tuple(hub_px), tuple(end_px), rim_color, max(1, _SS // 2), cv2.LINE_AA)
    hub = Ellipse(cx, cy, 0.08 * a, 0.08 * b, angle)
    _fill_ellipse(big, hub, 0.0, rim_color)
    if occluder:
        # A frame tube or a leg crossing the wheel.
        t0 = float(rng.uniform(0, math.pi))
        length = 1.4 * size
        thick = int(max(2, rng.uniform(0.04, 0.12) * size * _SS))
        ox, oy = cx + float(rng.uniform(-0.3, 0.3)) * a, cy + float(rng.uniform(-0.3, 0.3)) * a
        p0, p1 = rescale_pixel_coords(
            [[ox - length * math.cos(t0), oy - length * math.sin(t0)],
             [ox + length * math.cos(t0) * 0.3, oy + length * math.sin(t0) * 0.3]],
            _SS, _SS).round().astype(int)
        color = tuple(float(c) for c in rng.uniform(20, 220, size=3))
        cv2.line(big, tuple(p0), tuple(p1), color, thick, cv2.LINE_AA)
    img = cv2.resize(big, (w, h), interpolation=cv2.INTER_AREA)
    if blur_px >= 1.0:
        k = int(round(blur_px))
        kernel = np.zeros((k, k), np.float32)
        kernel[k // 2, :] = 1.0 / k
        img = cv2.filter2D(img, -1, kernel)
    img = img + rng.normal(0.0, noise_sigma, size=img.shape)
    image = np.clip(img, 0, 255).astype(np.uint8)
    # Motion blur along x widens the apparent ellipse by about blur/2 on each side; the box
    # follows the sharp ellipse as a detector trained on exact labels would.
    x0, y0, x1, y1 = ellipse_bounding_box(tyre)
    bw, bh = x1 - x0, y1 - y0
    jit = rng.uniform(-box_jitter, box_jitter, size=4) * np.array([bw, bh, bw, bh])
    box = (x0 - box_margin * bw + jit[0], y0 - box_margin * bh + jit[1],
           x1 + box_margin * bw + jit[2], y1 + box_margin * bh + jit[3])
    return SyntheticWheel(image, tyre, tuple(float(v) for v in box))
