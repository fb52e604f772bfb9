"""3D drawing primitives and their projection, clipping and rasterisation with cv2.

A Primitive holds base_link 3D points; Renderer code projects it with the CameraModel and draws it
with anti-aliased cv2 calls at sub-pixel precision (shift bits). The same rasteriser draws into
boolean masks for occlusion ground truth and into the shadow mask (points moved onto the road).
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace

import cv2
import numpy as np

from cyclist_state_ros.core.camera import CameraModel

SHIFT = 4  # sub-pixel bits for cv2 drawing
_SCALE = float(1 << SHIFT)
NEAR = 0.3  # m: near clipping plane in front of the camera

# Parts, for occlusion rules: what may hide a wheel's contour in the ground truth.
TYRE, RIM, SPOKE, HUB = 'tyre', 'rim', 'spoke', 'hub'
FRAME, RIDER, OBJECT = 'frame', 'rider', 'object'


@dataclass
class Primitive:
    """kind: 'poly' (filled, contours may be holes), 'tube' (thick polyline), 'sphere' (disc),
    'segments' (many thin straight lines: points[0] is (2N, 3) endpoint pairs)."""

    kind: str
    points: list[np.ndarray]  # poly: contours (N, 3); tube: one (N, 3) polyline; sphere: (1, 3)
    color: tuple[int, int, int]
    part: str = OBJECT
    radius: float = 0.0  # m: tube half-width or sphere radius
    min_px: float = 1.0  # thinnest drawn width in pixels (tubes)
    casts_shadow: bool = True
    wheel_key: tuple[int, int] | None = None  # (cyclist index, 0 rear / 1 front) for tyres
    # Parts of one wheel share the hub's depth when sorted, drawn in `order` (spokes under tyre).
    group: int | None = None
    order: int = 0
    holes: bool = True  # poly: contours after the first are holes (else all are outlines)
    # poly: the radius (m) of a round tube run along its one contour (a tyre's tread): drawn
    # is the contour grown by the tube's image radius, with the contour shrunk by it as the
    # opening when anything is left of it (a torus seen edge-on is a band without one).
    tube_radius: float = 0.0


@dataclass
class Projected:
    """A primitive in pixels, ready to draw."""

    kind: str
    contours: list[np.ndarray]  # float (N, 2) pixels
    color: tuple[int, int, int]
    part: str
    width_px: float
    depth: float
    bbox: tuple[float, float, float, float]
    wheel_key: tuple[int, int] | None = None
    owner: int = -1
    group: int | None = None
    order: int = 0
    holes: bool = True


def _clip_polygon_near(pc: np.ndarray, near: float) -> np.ndarray:
    """Sutherland-Hodgman clip of a closed polygon (optical coords) against z >= near."""
    inside = pc[:, 2] >= near
    if inside.all():
        return pc
    if not inside.any():
        return pc[:0]
    out = []
    n = len(pc)
    for i in range(n):
        a, b = pc[i], pc[(i + 1) % n]
        ia, ib = a[2] >= near, b[2] >= near
        if ia:
            out.append(a)
        if ia != ib:
            t = (near - a[2]) / (b[2] - a[2])
            out.append(a + t * (b - a))
    return np.array(out)


def _clip_polyline_near(pc: np.ndarray, near: float) -> list[np.ndarray]:
    """Split an open polyline (optical coords) into the pieces with z >= near."""
    inside = pc[:, 2] >= near
    if inside.all():
        return [pc]
    pieces, cur = [], []
    for i in range(len(pc)):
        if inside[i]:
            cur.append(pc[i])
        if i + 1 < len(pc) and inside[i] != inside[i + 1]:
            a, b = pc[i], pc[i + 1]
            t = (near - a[2]) / (b[2] - a[2])
            cur.append(a + t * (b - a))
            if not inside[i + 1]:
                pieces.append(np.array(cur))
                cur = []
    if cur:
        pieces.append(np.array(cur))
    return [p for p in pieces if len(p) >= 2]


def _to_pixels(camera: CameraModel, pc: np.ndarray) -> np.ndarray:
    return np.stack([camera.fx * pc[:, 0] / pc[:, 2] + camera.cx,
                     camera.fy * pc[:, 1] / pc[:, 2] + camera.cy], axis=1)


_POSE_CACHE: dict[int, tuple[CameraModel, np.ndarray, np.ndarray]] = {}


def _camera_pose(camera: CameraModel) -> tuple[np.ndarray, np.ndarray]:
    """Rotation and position of the camera, computed once per camera object."""
    hit = _POSE_CACHE.get(id(camera))
    if hit is None or hit[0] is not camera:
        hit = (camera, camera.rotation_base_from_optical, camera.position)
        if len(_POSE_CACHE) > 64:
            _POSE_CACHE.clear()
        _POSE_CACHE[id(camera)] = hit
    return hit[1], hit[2]


def project_primitive(camera: CameraModel, prim: Primitive, owner: int = -1) -> Projected | None:
    """Project and near-clip one primitive; None when nothing of it is in front of the camera."""
    rot, pos = _camera_pose(camera)
    if prim.kind == 'segments':
        # Many thin straight lines at once (spokes): (2N, 3) endpoints; lines reaching behind
        # the near plane are dropped, not clipped.
        pc = (prim.points[0] - pos) @ rot
        pc = pc.reshape(-1, 2, 3)
        pc = pc[(pc[:, :, 2] >= NEAR).all(axis=1)]
        if len(pc) == 0:
            return None
        uv = _to_pixels(camera, pc.reshape(-1, 3)).reshape(-1, 2, 2)
        depth = float(pc[:, :, 2].mean())
        width_px = max(2.0 * camera.fx * prim.radius / depth, prim.min_px)
        flat = uv.reshape(-1, 2)
        bbox = (float(flat[:, 0].min()), float(flat[:, 1].min()), float(flat[:, 0].max()),
                float(flat[:, 1].max()))
        return Projected('tube', list(uv), prim.color, prim.part, width_px, depth, bbox,
                         prim.wheel_key, owner, prim.group, prim.order)
    if prim.kind == 'sphere':
        pc = (prim.points[0].reshape(1, 3) - pos) @ rot
        if pc[0, 2] < NEAR + prim.radius:
            return None
        uv = _to_pixels(camera, pc)[0]
        r_px = camera.fx * prim.radius / pc[0, 2]
        return Projected('sphere', [uv.reshape(1, 2)], prim.color, prim.part, r_px,
                         float(pc[0, 2]),
                         (uv[0] - r_px, uv[1] - r_px, uv[0] + r_px, uv[1] + r_px),
                         prim.wheel_key, owner, prim.group, prim.order)
    if prim.kind == 'poly' and prim.tube_radius > 0.0:
        return _project_tube(camera, prim, owner)
    contours, depths = [], []
    width_px = 0.0
    for pts in prim.points:
        pc = (pts - pos) @ rot
        if prim.kind == 'poly':
            pc = _clip_polygon_near(pc, NEAR)
            if len(pc) >= 3:
                contours.append(_to_pixels(camera, pc))
                depths.append(pc[:, 2])
        else:
            for piece in _clip_polyline_near(pc, NEAR):
                contours.append(_to_pixels(camera, piece))
                depths.append(piece[:, 2])
    if not contours:
        return None
    depth = float(np.mean(np.concatenate(depths)))
    if prim.kind == 'tube':
        width_px = max(2.0 * camera.fx * prim.radius / depth, prim.min_px)
    allp = np.concatenate(contours)
    pad = width_px / 2
    bbox = (float(allp[:, 0].min() - pad), float(allp[:, 1].min() - pad),
            float(allp[:, 0].max() + pad), float(allp[:, 1].max() + pad))
    return Projected(prim.kind, contours, prim.color, prim.part, width_px, depth, bbox,
                     prim.wheel_key, owner, prim.group, prim.order, prim.holes)


def _fixed(pts: np.ndarray, offset: tuple[float, float] = (0.0, 0.0)) -> np.ndarray:
    p = (pts - np.asarray(offset)) * _SCALE
    return np.clip(np.round(p), -2 ** 24, 2 ** 24).astype(np.int32)


# cv2's anti-aliased fillPoly paints ~0.6 px beyond the true outline (and LINE_8 fills every
# pixel whose centre is within 0.5 px); contours are moved inward by these amounts so the drawn
# edge (50 % coverage) lies on the exact geometry of the tyres and rims, whose outlines are the
# ground-truth wheel ellipses (other parts keep cv2's outline: they carry no ground truth).
AA_FILL_GROWTH = 0.62
HARD_FILL_GROWTH = 0.5


def _signed_area(c: np.ndarray) -> float:
    x, y = c[:, 0], c[:, 1]
    return 0.5 * float(x[:-1] @ y[1:] - x[1:] @ y[:-1] + x[-1] * y[0] - x[0] * y[-1])


def offset_contour(c: np.ndarray, inward: float) -> np.ndarray:
    """Move each vertex of a closed contour by `inward` px toward its interior (miter-free)."""
    if len(c) < 3 or inward == 0.0:
        return c
    area = _signed_area(c)
    if abs(area) < 1e-9:
        return c
    tangent = np.empty_like(c)
    tangent[1:-1] = c[2:] - c[:-2]
    tangent[0] = c[1] - c[-1]
    tangent[-1] = c[0] - c[-2]
    norm = np.linalg.norm(tangent, axis=1, keepdims=True)
    tangent = tangent / np.maximum(norm, 1e-12)
    # Interior is to the left of the direction of travel for positive (y-down: clockwise) area.
    left = np.stack([tangent[:, 1], -tangent[:, 0]], axis=1)
    direction = -left if area > 0 else left
    return c + inward * direction


def rasterize(target: np.ndarray, proj: Projected, color=None, offset=(0.0, 0.0),
              antialias: bool = True) -> None:
    """Draw a projected primitive into an image or a uint8 mask (color given)."""
    col = proj.color if color is None else color
    line = cv2.LINE_AA if antialias else cv2.LINE_8
    if proj.kind == 'poly':
        contours = proj.contours
        if proj.part in (TYRE, RIM):
            # Exact outlines where the ground truth is measured: the first contour is the
            # outline, later ones are holes (grown, not shrunk). Other parts skip the cost.
            growth = AA_FILL_GROWTH if antialias else HARD_FILL_GROWTH
            contours = [offset_contour(c, growth if i == 0 or not proj.holes else -growth)
                        for i, c in enumerate(contours)]
        cv2.fillPoly(target, [_fixed(c, offset) for c in contours], col, line, SHIFT)
    elif proj.kind == 'tube':
        thickness = int(round(proj.width_px))
        if thickness <= 1 and antialias:
            cv2.polylines(target, [_fixed(c, offset) for c in proj.contours], False, col, 1,
                          line, SHIFT)
        else:
            cv2.polylines(target, [_fixed(c, offset) for c in proj.contours], False, col,
                          max(thickness, 1), line, SHIFT)
    elif proj.kind == 'sphere':
        center = _fixed(proj.contours[0], offset)[0]
        r = int(round(proj.width_px * _SCALE))
        if r >= 1:
            cv2.circle(target, (int(center[0]), int(center[1])), r, col, -1, line, SHIFT)
    else:
        raise ValueError(f'unknown primitive kind {proj.kind!r}')


@dataclass
class DrawList:
    """Projected primitives of one frame in drawing order (far objects first)."""

    items: list[Projected] = field(default_factory=list)

    def extend(self, projected: list[Projected]) -> None:
        self.items.extend(projected)


Box = tuple[float, float, float, float]


def bbox_intersects(a: Box, b: Box) -> bool:
    return a[0] <= b[2] and b[0] <= a[2] and a[1] <= b[3] and b[1] <= a[3]


def circle_points(center: np.ndarray, e1: np.ndarray, e2: np.ndarray, radius: float,
                  n: int, phase: float = 0.0) -> np.ndarray:
    """(n, 3) points of the 3D circle center + r (cos t e1 + sin t e2)."""
    t = phase + np.linspace(0.0, 2.0 * np.pi, n, endpoint=False)
    return center + radius * (np.cos(t)[:, None] * e1 + np.sin(t)[:, None] * e2)


def grown_contour(c: np.ndarray, radius: float, step: float = np.radians(10.0)) -> np.ndarray:
    """A closed convex contour grown by `radius` px with round corners (its Minkowski sum with
    a disc): each vertex becomes an arc between its two edges' outward normals, so the sharp
    tips of a thin ellipse's polygon end round, as a torus's outline does."""
    if len(c) < 3 or radius <= 0.0:
        return c
    sign = 1.0 if _signed_area(c) > 0 else -1.0  # y down: positive area runs clockwise
    edges = np.roll(c, -1, axis=0) - c
    # Outward normal of each edge (i -> i + 1), for either winding.
    normals = sign * np.stack([edges[:, 1], -edges[:, 0]], axis=1)
    normals /= np.maximum(np.linalg.norm(normals, axis=1, keepdims=True), 1e-12)
    out = []
    for i in range(len(c)):
        n0, n1 = normals[i - 1], normals[i]
        a0 = np.arctan2(n0[1], n0[0])
        turn = np.arctan2(n0[0] * n1[1] - n0[1] * n1[0], n0 @ n1)
        k = max(1, int(np.ceil(abs(turn) / step)))
        angles = a0 + turn * np.linspace(0.0, 1.0, k + 1)
        out.append(c[i] + radius * np.stack([np.cos(angles), np.sin(angles)], axis=1))
    return np.concatenate(out)


def _project_tube(camera: CameraModel, prim: Primitive, owner: int) -> Projected | None:
    """A round tube along a closed convex contour (a torus): outline = the projected contour
    grown by the tube's image radius at the contour's mean depth, opening = it shrunk by that
    radius (none when that would turn it inside out)."""
    proj = project_primitive(camera, replace(prim, tube_radius=0.0), owner)
    if proj is None or len(proj.contours) != 1:
        return proj
    centre_line = proj.contours[0]
    r_px = 0.5 * (camera.fx + camera.fy) * prim.tube_radius / proj.depth
    outline = grown_contour(centre_line, r_px)
    contours = [outline]
    opening = offset_contour(centre_line, r_px)
    area, area_line = _signed_area(opening), _signed_area(centre_line)
    if area * area_line > 0 and abs(area) > 1.0 and all(
            cv2.pointPolygonTest(centre_line.astype(np.float32), (float(x), float(y)), False) > 0
            for x, y in opening[::max(1, len(opening) // 16)]):
        contours.append(opening)
    bbox = (float(outline[:, 0].min()), float(outline[:, 1].min()), float(outline[:, 0].max()),
            float(outline[:, 1].max()))
    return Projected('poly', contours, prim.color, prim.part, 0.0, proj.depth, bbox,
                     prim.wheel_key, owner, prim.group, prim.order, prim.holes)
