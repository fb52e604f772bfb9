"""World geometry of a synthetic sequence: road frame, ego motion, cyclist paths, collisions.

World frame = base_link of the ego at the first frame (x forward, y left, z up). The road follows
the ego's path: road coordinates (s, d) are arc length along the ego's lane centre and lateral
offset to the left. The ego drives at constant speed and yaw rate, so the road is a straight line
(yaw rate 0) or a circular arc.
"""
from __future__ import annotations

from dataclasses import dataclass
import math

import numpy as np
from scipy.ndimage import gaussian_filter1d

from cyclist_state_ros.core.ego import EgoVehicle


@dataclass(frozen=True)
class EgoMotion:
    speed: float  # m/s forward
    yaw_rate: float  # rad/s

    @property
    def curvature(self) -> float:
        return self.yaw_rate / self.speed if self.speed > 1e-6 else 0.0

    def pose(self, t: np.ndarray | float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """World x, y, yaw of base_link at time(s) t."""
        t = np.asarray(t, dtype=float)
        s = self.speed * t
        return road_to_world(s, np.zeros_like(s), self.curvature) + (self.yaw_rate * t,)


def road_to_world(s: np.ndarray, d: np.ndarray, curvature: float) -> tuple[np.ndarray, np.ndarray]:
    """Road (s, d) -> world (x, y) for a road that is a line (curvature 0) or a circular arc."""
    s, d = np.asarray(s, dtype=float), np.asarray(d, dtype=float)
    if abs(curvature) < 1e-9:
        return s.copy(), d.copy()
    phi = s * curvature
    r = 1.0 / curvature - d
    return r * np.sin(phi), 1.0 / curvature - r * np.cos(phi)


def world_to_road(x: np.ndarray, y: np.ndarray, curvature: float) -> tuple[np.ndarray, np.ndarray]:
    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    if abs(curvature) < 1e-9:
        return x.copy(), y.copy()
    sign = math.copysign(1.0, curvature)
    vx, vy = x, y - 1.0 / curvature
    m = sign * np.hypot(vx, vy)
    phi = np.arctan2(vx * sign, -vy * sign)
    return phi / curvature, 1.0 / curvature - m


def road_heading(s: np.ndarray, curvature: float) -> np.ndarray:
    return np.asarray(s, dtype=float) * curvature


def world_to_base(points_xy: np.ndarray, ego_x: np.ndarray, ego_y: np.ndarray,
                  ego_yaw: np.ndarray) -> np.ndarray:
    """(..., 2) world points -> base_link of the ego pose(s) (broadcast over leading dims)."""
    dx = points_xy[..., 0] - ego_x
    dy = points_xy[..., 1] - ego_y
    c, s = np.cos(ego_yaw), np.sin(ego_yaw)
    return np.stack([c * dx + s * dy, -s * dx + c * dy], axis=-1)


@dataclass
class SpeedProfile:
    """Distance along the path as a function of time: constant speed, optional brake to a stop.

    u(t) = u0 + v t until u reaches stop_at - brake_distance, then constant deceleration to
    stop exactly at stop_at.
    """

    u0: float
    speed: float
    stop_at: float | None = None
    brake_distance: float = 0.0

    def distance(self, t: np.ndarray) -> np.ndarray:
        t = np.asarray(t, dtype=float)
        u = self.u0 + self.speed * t
        if self.stop_at is None:
            return u
        brake_at = self.stop_at - self.brake_distance
        t_brake = (brake_at - self.u0) / self.speed
        decel = self.speed ** 2 / (2.0 * self.brake_distance)
        tb = np.clip(t - t_brake, 0.0, self.speed / decel)
        braking = brake_at + self.speed * tb - 0.5 * decel * tb ** 2
        return np.where(t < t_brake, u, braking)

    def speed_at(self, t: np.ndarray) -> np.ndarray:
        t = np.asarray(t, dtype=float)
        if self.stop_at is None:
            return np.full_like(t, self.speed)
        brake_at = self.stop_at - self.brake_distance
        t_brake = (brake_at - self.u0) / self.speed
        decel = self.speed ** 2 / (2.0 * self.brake_distance)
        return np.where(t < t_brake, self.speed,
                        np.maximum(self.speed - decel * (t - t_brake), 0.0))


class CyclistPath:
    """A dense polyline in world x, y (spacing ~2 cm) with tangent heading and curvature."""

    def __init__(self, xy: np.ndarray) -> None:
        xy = np.asarray(xy, dtype=float)
        seg = np.hypot(*np.diff(xy, axis=0).T)
        keep = np.concatenate([[True], seg > 1e-9])
        xy = xy[keep]
        if len(xy) < 3:
            raise ValueError('cyclist path needs at least 3 distinct points')
        self.xy = xy
        self.u = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(xy, axis=0).T))])
        d = np.gradient(xy, self.u, axis=0)
        self.heading = np.unwrap(np.arctan2(d[:, 1], d[:, 0]))
        step = max(float(np.median(np.diff(self.u))), 1e-3)
        # Smoothed over ~0.3 m so the steering angle does not jitter with the polyline's corners.
        self.curvature = gaussian_filter1d(np.gradient(self.heading, self.u), 0.3 / step,
                                           mode='nearest')

    @property
    def length(self) -> float:
        return float(self.u[-1])

    def at(self, u: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Point x, y, heading, with straight extrapolation beyond both ends."""
        u = np.asarray(u, dtype=float)
        uc = np.clip(u, 0.0, self.length)
        x = np.interp(uc, self.u, self.xy[:, 0])
        y = np.interp(uc, self.u, self.xy[:, 1])
        h = np.interp(uc, self.u, self.heading)
        extra = u - uc
        return x + extra * np.cos(h), y + extra * np.sin(h), h

    def curvature_at(self, u: np.ndarray) -> np.ndarray:
        u = np.asarray(u, dtype=float)
        inside = (u >= 0.0) & (u <= self.length)
        return np.where(inside, np.interp(u, self.u, self.curvature), 0.0)


def polyline_from_road(points_sd: np.ndarray, curvature: float,
                       spacing: float = 0.02) -> np.ndarray:
    """Resample a road-coordinate polyline densely and map it to world x, y."""
    pts = np.asarray(points_sd, dtype=float)
    seg = np.hypot(*np.diff(pts, axis=0).T)
    u = np.concatenate([[0.0], np.cumsum(seg)])
    n = max(int(u[-1] / spacing) + 1, 3)
    uu = np.linspace(0.0, u[-1], n)
    s = np.interp(uu, u, pts[:, 0])
    d = np.interp(uu, u, pts[:, 1])
    x, y = road_to_world(s, d, curvature)
    return np.stack([x, y], axis=1)


@dataclass
class CyclistMotion:
    """A cyclist's path, speed profile and bicycle size; contact points and state at any time."""

    path: CyclistPath
    profile: SpeedProfile
    wheelbase: float

    def mid_distance(self, t: np.ndarray) -> np.ndarray:
        return self.profile.distance(t)

    def contacts(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(..., 2) world rear and front wheel contact points: the bicycle's chord on its path."""
        u = self.mid_distance(t)
        half = self.wheelbase / 2.0
        rx, ry, _ = self.path.at(u - half)
        fx, fy, _ = self.path.at(u + half)
        return np.stack([rx, ry], axis=-1), np.stack([fx, fy], axis=-1)

    def state(self, t: np.ndarray) -> dict[str, np.ndarray]:
        """World midpoint, frame heading, steering angle, speed and velocity at time(s) t."""
        t = np.asarray(t, dtype=float)
        rear, front = self.contacts(t)
        mid = 0.5 * (rear + front)
        heading = np.arctan2(front[..., 1] - rear[..., 1], front[..., 0] - rear[..., 0])
        u = self.mid_distance(t)
        speed = self.profile.speed_at(t)
        # Velocity of the recorded midpoint itself (central difference), so x, y and vx, vy agree.
        h = 1e-3
        r0, f0 = self.contacts(t - h)
        r1, f1 = self.contacts(t + h)
        vel = (0.5 * (r1 + f1) - 0.5 * (r0 + f0)) / (2.0 * h)
        # Kinematic bicycle: the front wheel points along the path at the front contact.
        _, _, front_tangent = self.path.at(u + self.wheelbase / 2.0)
        steer = np.angle(np.exp(1j * (front_tangent - heading)))
        # Steady-turn lean of a bicycle: tan(lean) = v^2 kappa / g (+ leans left).
        lean = np.clip(np.arctan(speed ** 2 * self.path.curvature_at(u) / 9.81), -0.5, 0.5)
        return {'x': mid[..., 0], 'y': mid[..., 1], 'heading': heading, 'steer': steer,
                'lean': lean,
                'speed': speed, 'vx': vel[..., 0], 'vy': vel[..., 1],
                'distance': u}


# ---------------------------------------------------------------- collision geometry

def _segment_hits_rect(p: np.ndarray, q: np.ndarray, ego: EgoVehicle) -> np.ndarray:
    """(..., 2) segments p-q in base_link -> (...) bool: the segment meets the footprint."""
    return segment_hits_box(p, q, -ego.rear_overhang, ego.x_front, -ego.width / 2.0,
                            ego.width / 2.0)


def segment_hits_box(p: np.ndarray, q: np.ndarray, x0: float, x1: float, y0: float,
                     y1: float) -> np.ndarray:
    """(..., 2) segments p-q -> (...) bool: the segment meets the box [x0, x1] x [y0, y1]."""
    d = q - p
    t_lo = np.zeros(p.shape[:-1])
    t_hi = np.ones(p.shape[:-1])
    ok = np.ones(p.shape[:-1], dtype=bool)
    # Liang-Barsky clipping against the four half planes.
    for axis, lo, hi in ((0, x0, x1), (1, y0, y1)):
        dd = d[..., axis]
        pp = p[..., axis]
        parallel = np.abs(dd) < 1e-12
        ok &= ~(parallel & ((pp < lo) | (pp > hi)))
        with np.errstate(divide='ignore', invalid='ignore'):
            ta = (lo - pp) / dd
            tb = (hi - pp) / dd
        t_enter = np.where(parallel, -np.inf, np.minimum(ta, tb))
        t_exit = np.where(parallel, np.inf, np.maximum(ta, tb))
        t_lo = np.maximum(t_lo, t_enter)
        t_hi = np.minimum(t_hi, t_exit)
    return ok & (t_lo <= t_hi)


def _point_segment_distance(c: np.ndarray, p: np.ndarray, q: np.ndarray) -> np.ndarray:
    d = q - p
    denom = np.maximum(np.sum(d * d, axis=-1), 1e-12)
    s = np.clip(np.sum((c - p) * d, axis=-1) / denom, 0.0, 1.0)
    closest = p + s[..., None] * d
    return np.linalg.norm(c - closest, axis=-1)


def segment_rect_distance(p: np.ndarray, q: np.ndarray, ego: EgoVehicle) -> np.ndarray:
    """(..., 2) segments in base_link -> exact distance to the footprint (0 when they meet)."""
    corners = [(-ego.rear_overhang, -ego.width / 2), (-ego.rear_overhang, ego.width / 2),
               (ego.x_front, -ego.width / 2), (ego.x_front, ego.width / 2)]
    dist = np.minimum(ego.distance(p), ego.distance(q))
    for cx, cy in corners:
        c = np.broadcast_to(np.array([cx, cy]), p.shape)
        dist = np.minimum(dist, _point_segment_distance(c, p, q))
    return np.where(_segment_hits_rect(p, q, ego), 0.0, dist)


def cyclist_segment_in_base(motion: CyclistMotion, ego_motion: EgoMotion,
                            t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    ex, ey, eyaw = ego_motion.pose(t)
    rear, front = motion.contacts(t)
    return world_to_base(rear, ex, ey, eyaw), world_to_base(front, ex, ey, eyaw)


def first_entry_time(motion: CyclistMotion, ego_motion: EgoMotion, ego: EgoVehicle,
                     t_end: float, coarse_dt: float = 0.005) -> float | None:
    """First time in [0, t_end] the cyclist's contact-point segment meets the footprint."""
    t = np.arange(0.0, t_end + coarse_dt, coarse_dt)
    t = t[t <= t_end + 1e-12]
    p, q = cyclist_segment_in_base(motion, ego_motion, t)
    hits = _segment_hits_rect(p, q, ego)
    if not hits.any():
        return None
    i = int(np.argmax(hits))
    if i == 0:
        return 0.0
    lo, hi = float(t[i - 1]), float(t[i])
    for _ in range(40):  # bisection to well below a microsecond
        mid = 0.5 * (lo + hi)
        p, q = cyclist_segment_in_base(motion, ego_motion, np.array([mid]))
        if _segment_hits_rect(p, q, ego)[0]:
            hi = mid
        else:
            lo = mid
    return hi


def min_footprint_distance(motion: CyclistMotion, ego_motion: EgoMotion, ego: EgoVehicle,
                           t_end: float, dt: float = 0.01) -> float:
    t = np.arange(0.0, t_end + dt, dt)
    p, q = cyclist_segment_in_base(motion, ego_motion, t)
    return float(segment_rect_distance(p, q, ego).min())
