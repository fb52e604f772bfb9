"""Pinhole camera on a vehicle: projection, back-projection onto the road, circles to ellipses.

Frames: base_link (x forward, y left, z up, origin mid rear axle on the road) and camera_optical
(x right, y down, z forward). Mounting follows TDCB's camera JSON: position x, y, z of the camera in
base_link, then yaw (about z, positive turns left), pitch (about y, positive looks down) and roll
(about x), applied as R = Rz(yaw) Ry(pitch) Rx(roll) to the forward-looking optical frame.
"""
from __future__ import annotations

from dataclasses import dataclass, replace
from functools import cached_property
import math

import numpy as np

from cyclist_state_ros.core.ellipse import ellipse_from_conic
from cyclist_state_ros.core.types import Ellipse

# Columns: optical x, y, z axes expressed in base_link for a level camera looking forward.
_OPTICAL_IN_BASE = np.array([[0.0, 0.0, 1.0],
                             [-1.0, 0.0, 0.0],
                             [0.0, -1.0, 0.0]])


def rescale_pixel_coords(coords: np.ndarray, scale_x: float, scale_y: float,
                         origin_x: float = 0.0, origin_y: float = 0.0) -> np.ndarray:
    """Pixel-index coordinates (pixel i's centre at i: the ground truth's and cv2 drawing's
    convention) of image A -> those of image B, where B's continuous coordinates (pixel i spans
    [i, i + 1): cv2.resize's convention) are (A's - origin) * scale. coords: (..., 2k) as x, y pairs.
    Scaling index coordinates directly would shift them by (scale - 1) / 2 px."""
    coords = np.asarray(coords, dtype=float)
    if coords.shape[-1] % 2:
        raise ValueError(f'coords must hold x, y pairs in the last axis, got shape {coords.shape}')
    reps = coords.shape[-1] // 2
    scale = np.tile([scale_x, scale_y], reps)
    origin = np.tile([origin_x, origin_y], reps)
    return (coords + 0.5 - origin) * scale - 0.5


@dataclass(frozen=True)
class CameraModel:
    """Intrinsics (pixels) and mounting (base_link, metres and radians) of one camera."""

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    x: float = 1.7
    y: float = 0.0
    z: float = 1.22
    yaw: float = 0.0
    pitch: float = 0.0
    roll: float = 0.0
    baseline: float = 0.0

    def __post_init__(self) -> None:
        if self.width <= 0 or self.height <= 0:
            raise ValueError(f'camera size must be positive, got {self.width}x{self.height}')
        if not (self.fx > 0 and self.fy > 0):
            raise ValueError(f'camera focal lengths must be positive, got fx={self.fx} fy={self.fy}')
        if self.z <= 0:
            raise ValueError(f'camera height z must be above the road, got {self.z}')

    @property
    def intrinsic_matrix(self) -> np.ndarray:
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    # Cached (the model is frozen) and read-only: the predictor asks for them for every frame.
    @cached_property
    def rotation_base_from_optical(self) -> np.ndarray:
        cy_, sy_ = math.cos(self.yaw), math.sin(self.yaw)
        cp, sp = math.cos(self.pitch), math.sin(self.pitch)
        cr, sr = math.cos(self.roll), math.sin(self.roll)
        rz = np.array([[cy_, -sy_, 0.0], [sy_, cy_, 0.0], [0.0, 0.0, 1.0]])
        ry = np.array([[cp, 0.0, sp], [0.0, 1.0, 0.0], [-sp, 0.0, cp]])
        rx = np.array([[1.0, 0.0, 0.0], [0.0, cr, -sr], [0.0, sr, cr]])
        rotation = rz @ ry @ rx @ _OPTICAL_IN_BASE
        rotation.setflags(write=False)
        return rotation

    @cached_property
    def position(self) -> np.ndarray:
        position = np.array([self.x, self.y, self.z])
        position.setflags(write=False)
        return position

    def scaled(self, width: int, height: int) -> 'CameraModel':
        """The same camera with its image resampled to width x height."""
        sx, sy = width / self.width, height / self.height
        cx, cy = rescale_pixel_coords([self.cx, self.cy], sx, sy)
        return replace(self, width=width, height=height, fx=self.fx * sx, fy=self.fy * sy,
                       cx=float(cx), cy=float(cy))

    def base_to_optical(self, points: np.ndarray) -> np.ndarray:
        """(N, 3) base_link points -> (N, 3) camera_optical points."""
        pts = np.atleast_2d(np.asarray(points, dtype=float))
        return (pts - self.position) @ self.rotation_base_from_optical

    def project(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(N, 3) base_link points -> (N, 2) pixels and an (N,) mask of points in front."""
        pc = self.base_to_optical(points)
        in_front = pc[:, 2] > 1e-6
        z = np.where(in_front, pc[:, 2], 1.0)
        uv = np.stack([self.fx * pc[:, 0] / z + self.cx, self.fy * pc[:, 1] / z + self.cy], axis=1)
        return uv, in_front

    def pixel_rays(self, uv: np.ndarray) -> np.ndarray:
        """(N, 2) pixels -> (N, 3) unit ray directions in base_link."""
        uv = np.atleast_2d(np.asarray(uv, dtype=float))
        d = np.stack([(uv[:, 0] - self.cx) / self.fx, (uv[:, 1] - self.cy) / self.fy,
                      np.ones(len(uv))], axis=1)
        d = d @ self.rotation_base_from_optical.T
        return d / np.linalg.norm(d, axis=1, keepdims=True)

    def pixel_to_plane(self, uv: np.ndarray, plane_z: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
        """Intersect pixel rays with the horizontal plane z = plane_z.

        Returns (N, 3) points and an (N,) mask of rays that hit the plane in front of the camera.
        """
        rays = self.pixel_rays(uv)
        dz = rays[:, 2]
        hits = dz < -1e-9 if plane_z < self.z else dz > 1e-9
        s = np.where(hits, (plane_z - self.z) / np.where(hits, dz, -1.0), np.nan)
        return self.position + s[:, None] * rays, hits

    def project_circle(self, center: np.ndarray, normal: np.ndarray,
                       radius: float) -> Ellipse | None:
        """Exact image ellipse of a 3D circle (base_link), or None if it is not fully in front."""
        normal = np.asarray(normal, dtype=float)
        normal = normal / np.linalg.norm(normal)
        helper = np.array([0.0, 0.0, 1.0]) if abs(normal[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
        e1 = np.cross(normal, helper)
        e1 /= np.linalg.norm(e1)
        e2 = np.cross(normal, e1)
        r_opt = self.rotation_base_from_optical.T
        c_opt = r_opt @ (np.asarray(center, dtype=float) - self.position)
        a_opt, b_opt = r_opt @ (radius * e1), r_opt @ (radius * e2)
        # Every point of the circle must be in front: depth c + a cos t + b sin t > 0.
        if c_opt[2] - math.hypot(a_opt[2], b_opt[2]) <= 1e-3:
            return None
        # Homography from the circle's plane (cos t, sin t, 1) to homogeneous pixels.
        hom = self.intrinsic_matrix @ np.stack([a_opt, b_opt, c_opt], axis=1)
        hinv = np.linalg.inv(hom)
        conic = hinv.T @ np.diag([1.0, 1.0, -1.0]) @ hinv
        return ellipse_from_conic(conic)

    def project_tyre(self, center: np.ndarray, normal: np.ndarray, radius: float,
                     tread_width: float) -> Ellipse | None:
        """Image ellipse of a tyre's outline, as a labeller draws it round the wheel: a tyre of
        outer `radius` with a round cross-section tread_width (m) across, i.e. a torus whose
        tube (radius tread_width / 2) runs round the circle of radius - tread_width / 2.
        tread_width 0 gives project_circle exactly; tread_width >= 2 radius (no tube circle
        left) is a ValueError.

        The outline is that circle's ellipse grown by the tube's image radius all round (the
        envelope of the tube's spheres, at the wheel centre's depth): seen from the side the
        tyre's outer circle, seen edge-on a band the tread wide with round ends, not a line.
        wheel_geometry takes the tread out again for the heading."""
        if tread_width <= 0.0:
            return self.project_circle(center, normal, radius)
        if tread_width >= 2.0 * radius:
            raise ValueError(f'tread_width {tread_width} must be less than the tyre diameter '
                             f'{2.0 * radius}')
        tube = 0.5 * tread_width
        mid = self.project_circle(center, normal, radius - tube)
        if mid is None:
            return None
        depth = float(self.base_to_optical(np.asarray(center, dtype=float)[None])[0, 2])
        grow = 0.5 * (self.fx + self.fy) * tube / depth
        return Ellipse(mid.center_x, mid.center_y, mid.semi_major + grow, mid.semi_minor + grow,
                       mid.angle)


def tdcb_default_camera(width: int = 2048, height: int = 1024) -> CameraModel:
    """A camera like TDCB's (Daimler stereo rig, left camera), scaled to width x height."""
    cam = CameraModel(width=2048, height=1024, fx=2262.52, fy=2265.30, cx=1096.98, cy=513.14,
                      x=1.7, y=0.1, z=1.22, yaw=-0.0195, pitch=0.038, roll=0.0, baseline=0.2093)
    return cam if (width, height) == (2048, 1024) else cam.scaled(width, height)


def camera_from_tdcb_json(data: dict, width: int = 2048, height: int = 1024,
                          source: str = 'camera JSON') -> CameraModel:
    """CameraModel from a TDCB camera JSON dict; errors name the source and the missing field."""
    try:
        intr, extr = data['intrinsic'], data['extrinsic']
        return CameraModel(width=width, height=height,
                           fx=float(intr['fx']), fy=float(intr['fy']),
                           cx=float(intr['u0']), cy=float(intr['v0']),
                           x=float(extr['x']), y=float(extr['y']), z=float(extr['z']),
                           yaw=float(extr['yaw']), pitch=float(extr['pitch']),
                           roll=float(extr['roll']), baseline=float(extr.get('baseline', 0.0)))
    except (KeyError, TypeError) as exc:
        raise ValueError(f'{source}: missing or malformed field {exc}') from None


def camera_to_tdcb_json(cam: CameraModel) -> dict:
    """The TDCB camera JSON dict of a CameraModel."""
    return {'intrinsic': {'fx': cam.fx, 'fy': cam.fy, 'u0': cam.cx, 'v0': cam.cy},
            'extrinsic': {'baseline': cam.baseline, 'x': cam.x, 'y': cam.y, 'z': cam.z,
                          'yaw': cam.yaw, 'pitch': cam.pitch, 'roll': cam.roll}}
