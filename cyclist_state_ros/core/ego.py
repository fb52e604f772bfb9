"""The ego vehicle's footprint in base_link (origin mid rear axle on the road, x forward, y left)."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class EgoVehicle:
    """Rectangle footprint: x in [-rear_overhang, length - rear_overhang], |y| <= width / 2."""

    length: float = 4.7
    width: float = 1.8
    rear_overhang: float = 1.0

    def __post_init__(self) -> None:
        if self.length <= 0 or self.width <= 0 or not 0 <= self.rear_overhang < self.length:
            raise ValueError(f'invalid ego vehicle size: length={self.length} width={self.width} '
                             f'rear_overhang={self.rear_overhang}')

    @property
    def x_front(self) -> float:
        return self.length - self.rear_overhang

    def contains(self, points: np.ndarray, margin: float = 0.0) -> np.ndarray:
        """(..., 2) base_link x, y -> (...) bool: inside the footprint grown by margin."""
        pts = np.asarray(points, dtype=float)
        x, y = pts[..., 0], pts[..., 1]
        return ((x >= -self.rear_overhang - margin) & (x <= self.x_front + margin)
                & (np.abs(y) <= self.width / 2 + margin))

    def distance(self, points: np.ndarray) -> np.ndarray:
        """(..., 2) -> (...) Euclidean distance from the footprint rectangle (0 inside)."""
        pts = np.asarray(points, dtype=float)
        dx = np.maximum(np.maximum(-self.rear_overhang - pts[..., 0], pts[..., 0] - self.x_front), 0.0)
        dy = np.maximum(np.abs(pts[..., 1]) - self.width / 2, 0.0)
        return np.hypot(dx, dy)
