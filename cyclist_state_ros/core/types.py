"""Plain dataclasses shared by the core algorithms and mirrored one to one by cyclist_state_msgs.

The only place that converts between these and ROS messages is cyclist_state_ros.conversions.
Units: pixels for image quantities; metres, seconds, radians in base_link otherwise.
"""
from __future__ import annotations

from dataclasses import dataclass, field
import math

import numpy as np

WHEEL_UNKNOWN = 0
WHEEL_FRONT = 1
WHEEL_REAR = 2

LEVEL_NONE = 0
LEVEL_CAUTION = 1
LEVEL_WARNING = 2
LEVEL_CRITICAL = 3
LEVEL_NAMES = {LEVEL_NONE: 'NONE', LEVEL_CAUTION: 'CAUTION', LEVEL_WARNING: 'WARNING',
               LEVEL_CRITICAL: 'CRITICAL'}


@dataclass
class Ellipse:
    """A filled image ellipse. angle: major axis from image +x toward +y, in [0, pi)."""

    center_x: float
    center_y: float
    semi_major: float
    semi_minor: float
    angle: float

    def __post_init__(self) -> None:
        if self.semi_minor > self.semi_major:
            self.semi_major, self.semi_minor = self.semi_minor, self.semi_major
            self.angle += math.pi / 2
        self.angle = float(self.angle % math.pi)


@dataclass
class WheelDetection:
    """One wheel box from the detector (pixels, inclusive-exclusive does not matter at float)."""

    x_min: float
    y_min: float
    x_max: float
    y_max: float
    score: float
    wheel: int = WHEEL_UNKNOWN
    cyclist_index: int = -1

    @property
    def width(self) -> float:
        return self.x_max - self.x_min

    @property
    def height(self) -> float:
        return self.y_max - self.y_min


@dataclass
class WheelEllipse:
    """A fitted wheel ellipse (the tyre's outer contour) and how well the image supports it.
    support 0 (from_box): no edge backs it, it is the detection box's inscribed ellipse, for an
    edge-on wheel the fitter could not fit (ellipse_fit.box_outline_ellipse); residual is NaN."""

    ellipse: Ellipse
    support: float
    residual: float
    detection_index: int = -1
    wheel: int = WHEEL_UNKNOWN
    cyclist_index: int = -1  # the detection's group (one cyclist's wheels), -1 unknown

    @property
    def from_box(self) -> bool:
        return self.support <= 0.0


@dataclass
class CyclistState:
    """Estimated cyclist state in base_link. covariance is 4x4 over (x, y, vx, vy)."""

    id: str
    x: float
    y: float
    vx: float
    vy: float
    heading: float
    speed: float
    covariance: np.ndarray = field(default_factory=lambda: np.eye(4))
    confidence: float = 0.0
    z: float = 0.0


@dataclass
class CollisionWarning:
    """A cyclist's predicted conflict with the ego corridor. predicted_path is (N, 2) x, y."""

    cyclist_id: str
    level: int
    probability: float
    time_to_collision: float = math.inf
    distance: float = math.inf
    predicted_path: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    path_dt: float = 0.1
