"""Ellipse parameterisations: geometric (center, semi-axes, angle) <-> conic, points, overlap.

Conic form: a x^2 + b x y + c y^2 + d x + e y + f = 0, stored as the symmetric 3x3 matrix
[[a, b/2, d/2], [b/2, c, e/2], [d/2, e/2, f]].
"""
from __future__ import annotations

import math

import numpy as np

from cyclist_state_ros.core.types import Ellipse


def conic_from_ellipse(ellipse: Ellipse) -> np.ndarray:
    """Symmetric 3x3 conic matrix of an ellipse, normalised so that f-block is negative inside."""
    c, s = math.cos(ellipse.angle), math.sin(ellipse.angle)
    a2, b2 = ellipse.semi_major ** 2, ellipse.semi_minor ** 2
    # Quadratic form for the centred, rotated ellipse.
    rot = np.array([[c, -s], [s, c]])
    q = rot @ np.diag([1.0 / a2, 1.0 / b2]) @ rot.T
    x0 = np.array([ellipse.center_x, ellipse.center_y])
    lin = -q @ x0
    const = x0 @ q @ x0 - 1.0
    return np.array([[q[0, 0], q[0, 1], lin[0]],
                     [q[1, 0], q[1, 1], lin[1]],
                     [lin[0], lin[1], const]])


def ellipse_from_conic(conic: np.ndarray) -> Ellipse | None:
    """Geometric parameters of a conic matrix, or None when it is not a real ellipse."""
    conic = 0.5 * (np.asarray(conic, dtype=float) + np.asarray(conic, dtype=float).T)
    q = conic[:2, :2]
    lin = conic[:2, 2]
    det_q = np.linalg.det(q)
    if not np.isfinite(det_q) or det_q <= 0.0:
        return None
    center = -np.linalg.solve(q, lin)
    const = conic[2, 2] + lin @ center
    if const == 0.0:
        return None
    # x^T (q / -const) x = 1 around the centre.
    m = q / -const
    evals, evecs = np.linalg.eigh(m)
    if evals[0] <= 0.0:
        return None
    # eigh sorts ascending: the smallest eigenvalue belongs to the major axis.
    semi_major = 1.0 / math.sqrt(evals[0])
    semi_minor = 1.0 / math.sqrt(evals[1])
    major_dir = evecs[:, 0]
    angle = math.atan2(major_dir[1], major_dir[0])
    return Ellipse(float(center[0]), float(center[1]), semi_major, semi_minor, angle)


def ellipse_points(ellipse: Ellipse, n: int = 64) -> np.ndarray:
    """(n, 2) points evenly spaced in the parametric angle along the ellipse."""
    t = np.linspace(0.0, 2.0 * math.pi, n, endpoint=False)
    c, s = math.cos(ellipse.angle), math.sin(ellipse.angle)
    px = ellipse.semi_major * np.cos(t)
    py = ellipse.semi_minor * np.sin(t)
    return np.stack([ellipse.center_x + c * px - s * py,
                     ellipse.center_y + s * px + c * py], axis=1)


def ellipse_bounding_box(ellipse: Ellipse) -> tuple[float, float, float, float]:
    """Tight axis-aligned box (x_min, y_min, x_max, y_max) of the ellipse."""
    c, s = math.cos(ellipse.angle), math.sin(ellipse.angle)
    a, b = ellipse.semi_major, ellipse.semi_minor
    half_w = math.sqrt((a * c) ** 2 + (b * s) ** 2)
    half_h = math.sqrt((a * s) ** 2 + (b * c) ** 2)
    return (ellipse.center_x - half_w, ellipse.center_y - half_h,
            ellipse.center_x + half_w, ellipse.center_y + half_h)


def ellipse_lowest_point(ellipse: Ellipse) -> tuple[float, float]:
    """Image point of the ellipse with the largest y (where a wheel touches the road)."""
    x_min, y_min, x_max, y_max = ellipse_bounding_box(ellipse)
    c, s = math.cos(ellipse.angle), math.sin(ellipse.angle)
    a, b = ellipse.semi_major, ellipse.semi_minor
    # y(t) = cy + a s cos t + b c sin t is largest at t = atan2(b c, a s).
    t = math.atan2(b * c, a * s)
    x = ellipse.center_x + a * c * math.cos(t) - b * s * math.sin(t)
    return x, y_max
