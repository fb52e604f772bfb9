"""Procedural surroundings: road texture in road coordinates, sky and skyline, static 3D clutter.

The road texture is an image over road coordinates (rows: s, columns: d) with asphalt, lane
marks, kerbs, sidewalks, grass, manholes and static shadows; the renderer looks every ground pixel
up in it, so it moves exactly with the ego. Static objects (buildings, trees, poles with round
traffic signs, parked cars with wheels, bollards) are Primitives in world coordinates, kept clear
of every cyclist's path and of the ego's lane.
"""
from __future__ import annotations

from dataclasses import dataclass, field
import math

import cv2
import numpy as np

from cyclist_state_ros.data.synth.geometry import road_heading, road_to_world, world_to_road
from cyclist_state_ros.data.synth.primitives import OBJECT, Primitive, circle_points
from cyclist_state_ros.data.synth.scenarios import RoadLayout, SceneSpec


@dataclass
class Lighting:
    sun_azimuth: float  # rad, world frame, direction the light comes from
    sun_elevation: float
    ambient: float  # 0..1 brightness of surfaces facing away from the sun
    shadow_strength: float  # 0..1 darkening inside shadows
    gain: tuple[float, float, float]  # BGR white balance and exposure
    gamma: float
    overcast: bool

    @property
    def to_sun(self) -> np.ndarray:
        ce = math.cos(self.sun_elevation)
        return np.array([ce * math.cos(self.sun_azimuth), ce * math.sin(self.sun_azimuth),
                         math.sin(self.sun_elevation)])

    def face_light(self, normal: np.ndarray) -> float:
        n = np.asarray(normal, dtype=float)
        n = n / max(np.linalg.norm(n), 1e-9)
        return float(self.ambient + (1 - self.ambient) * max(0.0, float(n @ self.to_sun)))


def sample_lighting(rng: np.random.Generator) -> Lighting:
    overcast = bool(rng.random() < 0.35)
    gain = tuple(float(g) for g in rng.uniform(0.85, 1.15, 3) * rng.uniform(0.6, 1.25))
    return Lighting(sun_azimuth=float(rng.uniform(-math.pi, math.pi)),
                    sun_elevation=float(rng.uniform(0.25, 1.2)),
                    ambient=float(rng.uniform(0.55, 0.8) if overcast else rng.uniform(0.35, 0.6)),
                    shadow_strength=float(rng.uniform(0.1, 0.25) if overcast
                                          else rng.uniform(0.3, 0.6)),
                    gain=gain, gamma=float(rng.uniform(0.8, 1.25)), overcast=overcast)


@dataclass
class RoadTexture:
    image: np.ndarray  # (rows over s, cols over d, 3) uint8 BGR
    blurred: np.ndarray  # the same, low-passed, for far away ground (less aliasing)
    s0: float
    d0: float
    resolution: float  # m per texel


def smooth_noise(rng: np.random.Generator, shape: tuple[int, int], scale: float) -> np.ndarray:
    h, w = shape
    sh, sw = max(int(h / scale), 2), max(int(w / scale), 2)
    small = rng.standard_normal((sh, sw)).astype(np.float32)
    return cv2.resize(small, (w, h), interpolation=cv2.INTER_CUBIC)


def build_road_texture(rng: np.random.Generator, road: RoadLayout, s_range: tuple[float, float],
                       d_range: tuple[float, float] = (-30.0, 30.0),
                       resolution: float = 0.04) -> RoadTexture:
    s0, s1 = s_range
    d0, d1 = d_range
    rows = int((s1 - s0) / resolution) + 1
    cols = int((d1 - d0) / resolution) + 1
    d = d0 + np.arange(cols) * resolution
    s = s0 + np.arange(rows) * resolution
    tex = np.empty((rows, cols, 3), np.float32)
    # Zones across the road.
    kerb_w = float(rng.uniform(0.15, 0.3))
    right_walk = (road.right_kerb - kerb_w - road.sidewalk_width, road.right_kerb - kerb_w)
    left_walk = (road.left_kerb + kerb_w, road.left_kerb + kerb_w + road.sidewalk_width)
    asphalt = np.array([rng.uniform(70, 130)] * 3) + rng.uniform(-8, 8, 3)
    walk = np.array([rng.uniform(110, 190)] * 3) + rng.uniform(-15, 15, 3)
    kerb_col = np.array([rng.uniform(150, 215)] * 3)
    verge = (np.array([60, 120, 80]) + rng.uniform(-25, 25, 3) if rng.random() < 0.6
             else np.array([90, 110, 120]) + rng.uniform(-20, 20, 3))
    zone = np.zeros(cols, np.int32)  # 0 verge, 1 walk, 2 kerb, 3 road
    zone[(d >= right_walk[0]) & (d < right_walk[1])] = 1
    zone[(d >= left_walk[0]) & (d < left_walk[1])] = 1
    zone[((d >= road.right_kerb - kerb_w) & (d < road.right_kerb))
         | ((d > road.left_kerb) & (d <= road.left_kerb + kerb_w))] = 2
    zone[(d >= road.right_kerb) & (d <= road.left_kerb)] = 3
    palette = np.stack([verge, walk, kerb_col, asphalt]).astype(np.float32)
    tex[:] = palette[zone][None, :, :]
    # Asphalt and verge grain at several scales.
    # Per-texel grain comes from a tile repeated along the road (cheap; the coarser layers
    # hide the repetition every ~20 m).
    tile_rows = min(rows, 512)
    fine = np.tile(rng.standard_normal((tile_rows, cols)).astype(np.float32),
                   (rows // tile_rows + 1, 1))[:rows]
    grain = (smooth_noise(rng, (rows, cols), 60) * rng.uniform(4, 12)
             + smooth_noise(rng, (rows, cols), 6) * rng.uniform(3, 8)
             + fine * rng.uniform(4, 10))
    tex += grain[:, :, None]
    if rng.random() < 0.7:  # worn tyre tracks in the ego lane and the oncoming lane
        for centre in (-0.8, 0.8, road.lane_width - 0.8, road.lane_width + 0.8):
            tex[:, np.abs(d - centre) < 0.35] *= float(rng.uniform(0.88, 0.97))
    # Paver grid on sidewalks.
    paver = float(rng.uniform(0.25, 0.5))
    walk_cols = zone == 1
    grid = (np.abs(((s[:, None] / paver) % 1.0) - 0.5) > 0.45) | \
        (np.abs(((d[None, :] / paver) % 1.0) - 0.5) > 0.45)
    tex[grid & walk_cols[None, :]] *= 0.8
    # Lane marks (white paint, slightly worn).
    paint = float(rng.uniform(190, 245))

    def mark(centre: float, width: float, dash: float | None, gap: float) -> None:
        cols_m = np.abs(d - centre) <= width / 2
        if dash is None:
            rows_m = np.ones(rows, bool)
        else:
            phase = rng.uniform(0, dash + gap)
            rows_m = ((s + phase) % (dash + gap)) < dash
        m = rows_m[:, None] & cols_m[None, :]
        wear = smooth_noise(rng, (rows, 1), 20)[:, 0]
        keep = (wear > -1.2)[:, None]
        tex[m & keep] = paint + rng.uniform(-10, 5)

    lw = road.lane_width
    mark(lw / 2, 0.12, float(rng.uniform(2.0, 4.0)), float(rng.uniform(4.0, 8.0)))
    mark(-lw / 2, 0.12 if road.bike_lane else 0.1, None if road.bike_lane or rng.random() < 0.6
         else 1.0, 1.0)
    mark(1.5 * lw, 0.1, None, 1.0)
    if road.bike_lane and rng.random() < 0.5:  # coloured bike lane
        band = (d > road.right_kerb) & (d < -lw / 2 - 0.06)
        tint = np.array([70, 80, 150]) if rng.random() < 0.5 else np.array([90, 140, 90])
        tex[:, band] = 0.5 * tex[:, band] + 0.5 * tint
    if rng.random() < 0.35:  # a zebra crossing somewhere ahead
        sz = rng.uniform(15, max(16, s1 - 40))
        rows_z = (s > sz) & (s < sz + 3.0)
        stripes = ((d / 0.5) % 2) < 1
        m = rows_z[:, None] & (stripes & (zone == 3))[None, :]
        tex[m] = paint
    # Patches, cracks and manholes (round things on the road that are not wheels).
    for _ in range(int(rng.integers(3, 12))):
        ps = rng.uniform(s0, s1)
        pd = rng.uniform(road.right_kerb, road.left_kerb)
        r0, c0 = int((ps - s0) / resolution), int((pd - d0) / resolution)
        hh, ww = int(rng.uniform(0.5, 4) / resolution), int(rng.uniform(0.5, 2.5) / resolution)
        sl = tex[max(r0, 0):r0 + hh, max(c0, 0):c0 + ww]
        sl *= float(rng.uniform(0.75, 1.15))
    for _ in range(int(rng.integers(2, 8))):
        ms = rng.uniform(s0 + 5, s1)
        md = rng.uniform(road.right_kerb + 0.5, road.left_kerb - 0.5)
        r_m = rng.uniform(0.28, 0.4)
        cen = (int((md - d0) / resolution * 16), int((ms - s0) / resolution * 16))
        cv2.circle(tex, cen, int(r_m / resolution * 16), tuple([float(rng.uniform(40, 80))] * 3),
                   -1, cv2.LINE_AA, 4)
        cv2.circle(tex, cen, int(r_m / resolution * 16), tuple([float(rng.uniform(120, 170))] * 3),
                   max(int(0.04 / resolution), 1), cv2.LINE_AA, 4)
        cv2.circle(tex, cen, int(0.6 * r_m / resolution * 16),
                   tuple([float(rng.uniform(50, 90))] * 3), max(int(0.025 / resolution), 1),
                   cv2.LINE_AA, 4)
    for _ in range(int(rng.integers(0, 6))):  # cracks
        pts = np.cumsum(rng.normal(0, 0.4, (12, 2)), axis=0) + [rng.uniform(s0, s1),
                                                                rng.uniform(-lw, lw * 1.5)]
        px = np.stack([(pts[:, 1] - d0) / resolution, (pts[:, 0] - s0) / resolution], 1)
        cv2.polylines(tex, [np.round(px * 16).astype(np.int32)], False, (40, 40, 40), 1,
                      cv2.LINE_AA, 4)
    # Static soft shadows of trees and buildings on the ground.
    if rng.random() < 0.7:
        blobs = smooth_noise(rng, (rows, cols), float(rng.uniform(40, 120)))
        shade = np.clip((blobs - 0.8) * 2.0, 0.0, 1.0) * float(rng.uniform(0.2, 0.45))
        tex *= (1.0 - shade)[:, :, None]
    tex = np.clip(tex, 0, 255).astype(np.uint8)
    blurred = cv2.GaussianBlur(tex, (0, 0), 2.0)
    return RoadTexture(tex, blurred, s0, d0, resolution)


# ---------------------------------------------------------------- sky and skyline

def build_sky_panorama(rng: np.random.Generator, width: int, height: int, horizon_row: float,
                       lighting: Lighting) -> np.ndarray:
    """(height, width, 3) sky with distant skyline silhouettes, indexed by azimuth columns."""
    rows = np.arange(height, dtype=np.float32)[:, None]
    if lighting.overcast:
        top = np.array([200, 200, 195]) * rng.uniform(0.75, 1.05)
        bottom = np.array([225, 225, 222]) * rng.uniform(0.8, 1.05)
    else:
        top = np.array([rng.uniform(170, 230), rng.uniform(110, 160), rng.uniform(50, 100)])
        bottom = np.array([rng.uniform(220, 250), rng.uniform(200, 235), rng.uniform(170, 220)])
    f = np.clip(rows / max(horizon_row, 1.0), 0, 1)[:, :, None]
    sky = (top * (1 - f) + bottom * f).astype(np.float32) * np.ones((1, width, 1), np.float32)
    # Clouds: wide, flat blobs (noise stretched horizontally), fading toward the horizon.
    scale = float(rng.uniform(0.05, 0.2)) * height
    clouds = cv2.resize(smooth_noise(rng, (height, max(int(width / 4), 2)), scale),
                        (width, height), interpolation=cv2.INTER_LINEAR)
    cloud_amt = np.clip((clouds - rng.uniform(0.3, 1.5)) * 0.8, 0, 1) * (1 - f[:, :, 0])
    sky = sky * (1 - 0.6 * cloud_amt[:, :, None]) + 240.0 * 0.6 * cloud_amt[:, :, None]
    # Distant skyline: buildings and tree lines as a height profile above the horizon.
    col = 0
    while col < width:
        w = int(rng.uniform(0.02, 0.12) * height)
        hgt = rng.uniform(0.0, 0.25) * height
        kind = rng.random()
        colour = (np.array([rng.uniform(60, 150)] * 3) + rng.uniform(-20, 20, 3) if kind < 0.6
                  else np.array([50, 90, 60]) + rng.uniform(-20, 20, 3))
        top_row = int(horizon_row - hgt)
        if kind >= 0.6:  # tree line: bumpy top
            bumps = (smooth_noise(rng, (1, w), 8)[0] * 0.04 * height).astype(int)
            for j in range(w):
                if col + j < width:
                    sky[max(top_row + bumps[j], 0):int(horizon_row) + 2, col + j] = colour
        else:
            sky[max(top_row, 0):int(horizon_row) + 2, col:col + w] = colour
            if hgt > 0.05 * height and rng.random() < 0.7:  # windows
                for wy in range(max(top_row, 0) + 4, int(horizon_row) - 2, 7):
                    sky[wy:wy + 3, col + 2:col + w - 2:6] *= 0.6
        col += w
    return np.clip(sky, 0, 255).astype(np.uint8)


# ---------------------------------------------------------------- static 3D objects

@dataclass
class StaticObject:
    primitives: list[Primitive]
    center: np.ndarray  # world x, y for depth sorting
    name: str
    occluder: bool = True
    radius: float = 0.0  # bounding sphere around (center, z = radius / 2), for view culling

    def __post_init__(self) -> None:
        if self.radius == 0.0:
            pts = np.concatenate([np.concatenate(p.points) for p in self.primitives])
            extra = max((p.radius for p in self.primitives), default=0.0)
            c = np.array([self.center[0], self.center[1], 0.0])
            self.radius = float(np.max(np.linalg.norm(pts - c, axis=1))) + extra


@dataclass
class StaticScene:
    objects: list[StaticObject] = field(default_factory=list)


def _box_faces(center_sd: tuple[float, float], size: tuple[float, float, float], z0: float,
               road: RoadLayout, color: np.ndarray, lighting: Lighting,
               yaw_extra: float = 0.0) -> list[Primitive]:
    """Faces of a box standing on the road at road coords, aligned with the road there."""
    s_c, d_c = center_sd
    x, y = road_to_world(np.array([s_c]), np.array([d_c]), road.curvature)
    yaw = float(road_heading(np.array([s_c]), road.curvature)[0]) + yaw_extra
    c, sn = math.cos(yaw), math.sin(yaw)
    ax = np.array([c, sn, 0.0])
    ay = np.array([-sn, c, 0.0])
    az = np.array([0.0, 0.0, 1.0])
    half = np.array(size) / 2
    base = np.array([x[0], y[0], z0 + half[2]])
    prims = []
    for axis, sign in ((ax, 1), (ax, -1), (ay, 1), (ay, -1), (az, 1)):
        n = axis * sign
        axes = (ax, ay, az)
        idx_n = next(i for i, a in enumerate(axes) if a is axis)
        others = [axes[i] for i in range(3) if i != idx_n]
        ext = [half[i] for i in range(3) if i != idx_n]  # half extents along the other axes
        fc = base + n * half[idx_n]
        u, v = others
        quad = np.stack([fc + u * ext[0] + v * ext[1], fc - u * ext[0] + v * ext[1],
                         fc - u * ext[0] - v * ext[1], fc + u * ext[0] - v * ext[1]])
        shade = lighting.face_light(n)
        face_col = tuple(int(v_) for v_ in np.clip(color * shade, 0, 255))
        prims.append(Primitive('poly', [quad], face_col, OBJECT))
    return prims


def _far_from_paths(s: float, d: float, radius: float, path_sd: np.ndarray) -> bool:
    if len(path_sd) == 0:
        return True
    return bool(np.min(np.hypot(path_sd[:, 0] - s, path_sd[:, 1] - d)) > radius)


def build_static_scene(rng: np.random.Generator, scene: SceneSpec, lighting: Lighting,
                       s_range: tuple[float, float], density: float = 1.0,
                       occluder_rate: float = 0.5) -> StaticScene:
    road = scene.road
    # Where cyclists ride (road coords), objects must not stand there.
    t = np.linspace(0, scene.duration + 2.0, 200)
    pts = []
    for cyc in scene.cyclists:
        rear, front = cyc.motion.contacts(t)
        for p in (rear, front):
            s_, d_ = world_to_road(p[:, 0], p[:, 1], road.curvature)
            pts.append(np.stack([s_, d_], 1))
    path_sd = np.concatenate(pts) if pts else np.zeros((0, 2))
    out = StaticScene()
    s0, s1 = s_range
    kerb_r, kerb_l = road.right_kerb, road.left_kerb

    def light(col) -> tuple[int, int, int]:
        return tuple(int(v) for v in np.clip(np.asarray(col) * (lighting.ambient + 0.3), 0, 255))


    # Buildings along both sides behind the sidewalks.
    for side in (-1, 1):
        s = s0 + rng.uniform(0, 10)
        edge = (kerb_r - road.sidewalk_width - 0.3) if side < 0 \
            else (kerb_l + road.sidewalk_width + 0.3)
        while s < s1:
            length = rng.uniform(6, 30)
            if rng.random() < 0.75 * density:
                setback = rng.uniform(0.5, 12)
                depth = rng.uniform(6, 12)
                height = rng.uniform(3, 18)
                d_c = edge + side * (setback + depth / 2)
                colour = np.array([rng.uniform(60, 220)] * 3) + rng.uniform(-30, 30, 3)
                if _far_from_paths(s + length / 2, d_c, max(length, depth) / 2 + 1.0, path_sd):
                    prims = _box_faces((s + length / 2, d_c), (length, depth, height), 0.0, road,
                                       colour, lighting)
                    # Windows on the face toward the road.
                    face_d = d_c - side * depth / 2 - side * 0.02
                    win = light(np.array([rng.uniform(30, 90)] * 3) + [10, 5, 0])
                    windows = []
                    for wz in np.arange(1.2, height - 0.8, rng.uniform(2.8, 3.4)):
                        for ws in np.arange(s + 1.0, s + length - 1.0, rng.uniform(2.0, 3.5)):
                            ss = np.array([ws, ws + 1.2, ws + 1.2, ws])
                            xw, yw = road_to_world(ss, np.full(4, face_d), road.curvature)
                            zw = np.array([wz, wz, wz + 1.3, wz + 1.3])
                            windows.append(np.stack([xw, yw, zw], 1))
                    if windows:  # one primitive of separate outlines, drawn after the walls
                        prims.append(Primitive('poly', windows, win, OBJECT, casts_shadow=False,
                                               holes=False, order=1, group=0))
                    cx, cy = road_to_world(np.array([s + length / 2]), np.array([d_c]),
                                           road.curvature)
                    out.objects.append(StaticObject(prims, np.array([cx[0], cy[0]]), 'building'))
            s += length + rng.uniform(0, 8)
    # Avenues: rows of tall trees along both sidewalks (as on many TDCB streets).
    if rng.random() < 0.45 * density:
        spacing = rng.uniform(6.0, 12.0)
        for side in (-1, 1):
            kerb = kerb_r if side < 0 else kerb_l
            d_row = kerb + side * rng.uniform(0.6, max(road.sidewalk_width - 0.4, 0.7))
            for s_c in np.arange(s0 + rng.uniform(0, spacing), s1, spacing):
                s_t = s_c + rng.uniform(-0.8, 0.8)
                if _far_from_paths(s_t, d_row, 1.2, path_sd):
                    out.objects.append(_street_item(rng, 'tall_tree', s_t, d_row, side, road,
                                                    light))
    # Trees, poles with round signs, bollards on the sidewalks and verges.
    n_items = int(rng.integers(8, 24) * density * (s1 - s0) / 150.0)
    for _ in range(n_items):
        kind = rng.choice(['tree', 'sign', 'sign', 'bollard', 'pole'])
        side = -1 if rng.random() < 0.6 else 1
        if side < 0:
            d_c = rng.uniform(kerb_r - road.sidewalk_width - 2.0, kerb_r - 0.4)
        else:
            d_c = rng.uniform(kerb_l + 0.4, kerb_l + road.sidewalk_width + 2.0)
        s_c = rng.uniform(s0 + 3, s1)
        if not _far_from_paths(s_c, d_c, 1.2, path_sd):
            continue
        out.objects.append(_street_item(rng, str(kind), s_c, d_c, side, road, light))
    # Parked cars along the right kerb (their wheels are round non-bicycle distractors).
    n_cars = int(rng.integers(0, 6) * density)
    for _ in range(n_cars):
        side = -1 if rng.random() < 0.7 else 1
        d_c = (kerb_r + 1.0) if side < 0 else (kerb_l - 1.0)
        s_c = rng.uniform(s0 + 5, s1)
        if not _far_from_paths(s_c, d_c, 3.0, path_sd) or abs(d_c) < 2.2:
            continue
        out.objects.append(_parked_car(rng, road, lighting, s_c, d_c, side))
    # Deliberate occluders: street furniture on the line of sight to a cyclist at some moment,
    # off the car's lane and clear of every cyclist's path.
    cam_x = 1.7
    for cyc in scene.cyclists:
        if rng.random() > occluder_rate:
            continue
        for _try in range(10):
            tt = rng.uniform(0.0, max(scene.duration, 1e-3))
            mid = cyc.motion.state(np.array([tt]))
            ex, ey, eyaw = scene.ego_motion.pose(np.array([tt]))
            cx = ex[0] + cam_x * math.cos(eyaw[0])
            cy = ey[0] + cam_x * math.sin(eyaw[0])
            f = rng.uniform(0.35, 0.8)
            px = cx + f * (float(mid['x'][0]) - cx)
            py = cy + f * (float(mid['y'][0]) - cy)
            s_o, d_o = world_to_road(np.array([px]), np.array([py]), road.curvature)
            s_o, d_o = float(s_o[0]), float(d_o[0])
            if abs(d_o) < road.lane_width / 2 + 0.6 or not _far_from_paths(s_o, d_o, 1.2,
                                                                               path_sd):
                continue
            kind = str(rng.choice(['bollard', 'pole', 'sign', 'tree']))
            out.objects.append(_street_item(rng, kind, s_o, d_o, -1 if d_o < 0 else 1, road,
                                            light))
            break
    return out


def _street_item(rng: np.random.Generator, kind: str, s_c: float, d_c: float, side: int,
                 road: RoadLayout, light) -> StaticObject:
    """A tree, pole, round traffic sign or bollard standing at road coordinates (s_c, d_c)."""
    x, y = road_to_world(np.array([s_c]), np.array([d_c]), road.curvature)
    base = np.array([x[0], y[0], 0.0])
    yaw = float(road_heading(np.array([s_c]), road.curvature)[0])
    prims: list[Primitive] = []
    if kind == 'tall_tree':
        h = rng.uniform(5.0, 9.0)
        prims.append(Primitive('tube', [np.stack([base, base + [0, 0, h]])],
                               light(np.array([45, 60, 75]) * rng.uniform(0.7, 1.3)), OBJECT,
                               radius=rng.uniform(0.12, 0.28)))
        green = np.array([50, 100, 70]) + rng.uniform(-30, 30, 3)
        for _k in range(int(rng.integers(3, 7))):
            off = rng.normal(0, 1.0, 3) * [1, 1, 0.6]
            prims.append(Primitive('sphere', [(base + [0, 0, h] + off).reshape(1, 3)],
                                   light(green * rng.uniform(0.7, 1.2)), OBJECT,
                                   radius=rng.uniform(1.2, 2.6)))
    elif kind == 'tree':
        h = rng.uniform(2.5, 4.5)
        prims.append(Primitive('tube', [np.stack([base, base + [0, 0, h]])],
                               light((40, 60, 90)), OBJECT, radius=rng.uniform(0.08, 0.2)))
        green = np.array([40, 110, 60]) + rng.uniform(-30, 30, 3)
        for _k in range(int(rng.integers(2, 5))):
            off = rng.normal(0, 0.5, 3) * [1, 1, 0.5]
            prims.append(Primitive('sphere', [(base + [0, 0, h + 0.5] + off).reshape(1, 3)],
                                   light(green * rng.uniform(0.8, 1.2)), OBJECT,
                                   radius=rng.uniform(0.9, 1.8)))
    elif kind in ('sign', 'pole'):
        h = rng.uniform(2.0, 3.2)
        prims.append(Primitive('tube', [np.stack([base, base + [0, 0, h]])],
                               light((150, 150, 150)), OBJECT, radius=0.035))
        if kind == 'sign':
            # Round sign facing the traffic: circle in the plane normal to the road direction.
            center = base + [0, 0, h - 0.1]
            facing = np.array([math.cos(yaw), math.sin(yaw), 0.0]) * (-1 if side < 0 else 1)
            e1 = np.array([-facing[1], facing[0], 0.0])
            e2 = np.array([0.0, 0.0, 1.0])
            r = rng.uniform(0.3, 0.42)
            center = center + facing * 0.05
            style = rng.random()
            ring_col = light((30, 30, 200)) if style < 0.7 else light((160, 90, 20))
            inner_col = light((235, 235, 235)) if style < 0.5 else light((170, 80, 20))
            prims.append(Primitive('poly', [circle_points(center, e1, e2, r, 48)], ring_col,
                                   OBJECT))
            prims.append(Primitive('poly', [circle_points(center + facing * 0.005, e1, e2,
                                                          r * 0.78, 48)], inner_col, OBJECT))
            if rng.random() < 0.5:
                prims.append(Primitive('tube', [np.stack([center + facing * 0.01 - e1 * r * 0.5,
                                                          center + facing * 0.01 + e1 * r * 0.5])],
                                       light((20, 20, 20)), OBJECT, radius=0.05))
        else:
            prims.append(Primitive('sphere', [(base + [0, 0, h]).reshape(1, 3)],
                                   light((200, 220, 230)), OBJECT, radius=0.15))
    else:  # bollard
        prims.append(Primitive('tube', [np.stack([base, base + [0, 0, 0.9]])],
                               light(tuple(int(v) for v in rng.integers(40, 220, 3))), OBJECT,
                               radius=rng.uniform(0.06, 0.12)))
    return StaticObject(prims, base[:2], str(kind))


@dataclass(frozen=True)
class CarLook:
    """Size and colours of a car (parked or moving)."""

    length: float
    width: float
    colour: tuple[float, float, float]
    wheel_radius: float
    hub_grey: float
    cabin_offset: float


def sample_car_look(rng: np.random.Generator) -> CarLook:
    return CarLook(length=float(rng.uniform(3.8, 4.8)), width=float(rng.uniform(1.65, 1.85)),
                   colour=tuple(float(v) for v in rng.integers(20, 235, 3)),
                   wheel_radius=float(rng.uniform(0.29, 0.34)),
                   hub_grey=float(rng.uniform(90, 190)),
                   cabin_offset=float(rng.uniform(-0.4, 0.1)))


def car_primitives(look: CarLook, road: RoadLayout, lighting: Lighting, s_c: float, d_c: float,
                   reverse: bool = False) -> tuple[list[Primitive], np.ndarray]:
    """A car standing at road coordinates, along the road (reverse: facing the other way)."""
    colour = np.array(look.colour)
    length, width = look.length, look.width
    cabin = look.cabin_offset * (-1 if reverse else 1)
    prims = _box_faces((s_c, d_c), (length, width, 0.75), 0.3, road, colour, lighting)
    prims += _box_faces((s_c + cabin, d_c), (length * 0.5, width * 0.9, 0.5), 1.05, road,
                        colour * 0.45 + 20, lighting)
    yaw = float(road_heading(np.array([s_c]), road.curvature)[0])
    fwd = np.array([math.cos(yaw), math.sin(yaw), 0.0])
    left = np.array([-fwd[1], fwd[0], 0.0])
    x, y = road_to_world(np.array([s_c]), np.array([d_c]), road.curvature)
    centre = np.array([x[0], y[0], 0.0])
    r = look.wheel_radius
    tyre = tuple(int(v) for v in np.full(3, 25 * (lighting.ambient + 0.4)))
    hubc = tuple(int(v) for v in np.full(3, look.hub_grey * (lighting.ambient + 0.3)))
    up = np.array([0.0, 0.0, 1.0])
    heading = -1.0 if reverse else 1.0
    lit = lighting.ambient + 0.5
    lamp_front = tuple(int(v) for v in np.clip(np.array([200, 235, 245]) * lit, 0, 255))
    lamp_rear = tuple(int(v) for v in np.clip(np.array([30, 30, 200]) * lit, 0, 255))
    for end, lamp in ((1.0, lamp_front), (-1.0, lamp_rear)):
        face = centre + fwd * (heading * end * (length / 2 + 0.01))
        for side in (1.0, -1.0):
            c0 = face + left * side * (width / 2 - 0.3) + up * 0.85
            quad = np.stack([c0 - left * 0.15 - up * 0.07, c0 + left * 0.15 - up * 0.07,
                             c0 + left * 0.15 + up * 0.07, c0 - left * 0.15 + up * 0.07])
            prims.append(Primitive('poly', [quad], lamp, OBJECT, casts_shadow=False))
    for ax in (length * 0.32, -length * 0.32):
        for lat in (width / 2 + 0.01, -width / 2 - 0.01):
            wc = centre + fwd * ax + left * lat + [0, 0, r]
            prims.append(Primitive('poly', [circle_points(wc, fwd, up, r, 40)], tyre, OBJECT))
            prims.append(Primitive('poly', [circle_points(wc + left * np.sign(lat) * 0.01, fwd,
                                                          up, r * 0.6, 32)], hubc, OBJECT))
    return prims, centre[:2]


@dataclass(frozen=True)
class MovingCar:
    """A car driving along the road at constant speed (negative: toward the ego)."""

    look: CarLook
    s0: float
    d: float
    speed: float

    def s_at(self, t: float | np.ndarray) -> float | np.ndarray:
        return self.s0 + self.speed * np.asarray(t)


def sample_traffic(rng: np.random.Generator, scene: SceneSpec, path_sd_at) -> list[MovingCar]:
    """Oncoming cars in the other lane and cars pulling away ahead in the ego's lane; each kept
    >= 3 m from every cyclist at all times (path_sd_at(t) -> (N, 2) cyclist road points)."""
    road = scene.road
    ego_v = scene.ego_motion.speed
    t = np.linspace(0.0, scene.duration + 2.0, 120)
    cyclists = path_sd_at(t)  # (cyclists * points, T, 2)
    cars = []
    for _ in range(int(rng.integers(0, 4))):
        if rng.random() < 0.7:
            speed = -float(rng.uniform(5.0, 14.0))
            d = road.lane_width + float(rng.uniform(-0.3, 0.3))
            s0 = float(rng.uniform(15.0, 40.0 + (ego_v - speed) * scene.duration))
        else:
            speed = ego_v + float(rng.uniform(1.0, 5.0))
            d = float(rng.uniform(-0.2, 0.2))
            s0 = float(rng.uniform(12.0, 40.0))
        car = MovingCar(sample_car_look(rng), s0, d, speed)
        cs = car.s_at(t)
        if len(cyclists):
            gap = np.hypot(cyclists[..., 0] - cs[None, :], cyclists[..., 1] - car.d)
            if gap.min() < 3.0:
                continue
        if any(np.min(np.abs(car.s_at(t) - o.s_at(t))) < 7.0 and abs(o.d - car.d) < 1.5
               for o in cars):
            continue
        cars.append(car)
    return cars


def _parked_car(rng: np.random.Generator, road: RoadLayout, lighting: Lighting, s_c: float,
                d_c: float, side: int) -> StaticObject:
    prims, centre = car_primitives(sample_car_look(rng), road, lighting, s_c, d_c)
    return StaticObject(prims, centre, 'car')
