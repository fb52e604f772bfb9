"""Frame renderer: projects the 3D scene with the CameraModel, paints far to near, measures truth.

Per frame: sky and skyline (or a real road photo), the road texture looked up per ground pixel,
cast shadows, then static objects and cyclists sorted far to near (painter's algorithm; within an
object its primitives far to near, the parts of a wheel together), then camera effects (exposure,
white balance, gamma, motion blur, defocus, vignetting, sensor noise, JPEG artefacts).

Ground truth from the same geometry (cyclist_wheel_circles gives the 3D wheel circles without
rendering):
- each wheel's ellipse is CameraModel.project_tyre of the tyre, a torus of the tread's width
  round its outer 3D circle (the outline drawn: an edge-on tyre is a band);
- visible_fraction is the fraction (by image arc length) of that outer contour inside the image and
  not covered by anything drawn later: other cyclists, static objects, moving cars, the ego's
  bonnet, and the cyclist's own rider, frame tubes, mudguards, cranks and other wheel (only the
  wheel's own hub and sidewall band, drawn after its tyre but inside its outer contour, are
  skipped). The occluders are rasterised anti-aliased into a mask, as in the image, and a contour
  sample is hidden where they cover at least half of its pixel;
- a cyclist box is the extent of everything drawn for it (bicycle and rider), clipped to the image
  (out_of_image when clipping cut it); occluded>10/40/80 from the fraction of its in-image
  silhouette covered by later-drawn other objects.
"""
from __future__ import annotations

from dataclasses import dataclass
import functools
import math
from pathlib import Path

import cv2
import numpy as np

from cyclist_state_ros.core.camera import CameraModel
from cyclist_state_ros.core.ellipse import ellipse_bounding_box
from cyclist_state_ros.core.overlay import draw_ellipse
from cyclist_state_ros.core.types import Ellipse, WHEEL_FRONT, WHEEL_REAR
from cyclist_state_ros.data.groundtruth import CyclistTruth, EgoTruth, FrameTruth, WheelTruth
from cyclist_state_ros.data.tdcb import list_images
from cyclist_state_ros.data.synth.bicycle import (BicyclePose, WheelCircle, bicycle_primitives,
                                                  circle_n_for, wheel_circles)
from cyclist_state_ros.data.synth.geometry import world_to_base, world_to_road
from cyclist_state_ros.data.synth.primitives import (NEAR, OBJECT, Primitive, Projected,
                                                     bbox_intersects, project_primitive,
                                                     rasterize)
from cyclist_state_ros.data.synth.scenarios import CyclistSpec, SceneSpec
from cyclist_state_ros.data.synth.scene import (Lighting, build_road_texture, build_sky_panorama,
                                                build_static_scene, car_primitives,
                                                sample_lighting, sample_traffic)

HOOD_OWNER = -3  # owner id of the ego's bonnet in the draw order
# A contour sample counts as hidden when occluders cover at least half of its pixel: the mask is
# drawn anti-aliased like the image, so thin tubes (mudguards, frame) hide what they visibly hide.
HIDDEN_COVERAGE = 128


@dataclass
class CyclistBox:
    trackid: str
    box: tuple[int, int, int, int]  # mincol, minrow, maxcol, maxrow (clipped, integer)
    out_of_image: bool
    occluded: float  # fraction of the in-image silhouette hidden by other objects


@dataclass
class RenderedFrame:
    image: np.ndarray
    truth: FrameTruth
    boxes: list[CyclistBox]


@dataclass
class Effects:
    gain: np.ndarray  # BGR
    gamma: float
    blur_length: float  # px, motion blur
    blur_angle: float
    defocus: float  # px sigma
    noise_sigma: float
    jpeg_quality: int | None
    vignette: float
    saturation: float = 1.0  # 0 grey .. 1 as rendered (real dash cameras are often washed out)


def sample_effects(rng: np.random.Generator, lighting: Lighting, width: int) -> Effects:
    scale = width / 2048.0
    return Effects(gain=np.array(lighting.gain), gamma=lighting.gamma,
                   blur_length=float(rng.uniform(0, 7) * scale if rng.random() < 0.5 else 0.0),
                   blur_angle=float(rng.uniform(-0.3, 0.3) if rng.random() < 0.7
                                    else rng.uniform(0, math.pi)),
                   defocus=float(rng.uniform(0.0, 1.2) * max(scale, 0.5) if rng.random() < 0.4
                                 else 0.0),
                   noise_sigma=float(rng.uniform(1.0, 7.0)),
                   jpeg_quality=int(rng.integers(35, 92)) if rng.random() < 0.5 else None,
                   vignette=float(rng.uniform(0.0, 0.35)),
                   saturation=float(rng.uniform(0.35, 1.0)))


def load_backgrounds(folder: Path) -> list[Path]:
    return list_images(folder, 'backgrounds')


def bicycle_pose(cyclist: CyclistSpec, t: float, ego_x: float, ego_y: float, ego_yaw: float
                 ) -> tuple[BicyclePose, dict[str, float]]:
    """The bicycle's pose in base_link of the ego pose at time t, and its world state."""
    st = cyclist.motion.state(np.array([t]))
    st = {key: float(v[0]) for key, v in st.items()}
    rear, _front = cyclist.motion.contacts(np.array([t]))
    rear_b = world_to_base(rear, ego_x, ego_y, ego_yaw)[0]
    wheel_angle = st['distance'] / (cyclist.bike.wheel_diameter / 2)
    pose = BicyclePose(rear_x=float(rear_b[0]), rear_y=float(rear_b[1]),
                       heading=st['heading'] - ego_yaw, steer=st['steer'], lean=st['lean'],
                       wheel_angle=-wheel_angle,
                       crank_angle=(cyclist.bike.crank_phase
                                    - wheel_angle * cyclist.bike.gear_ratio))
    return pose, st


def cyclist_wheel_circles(scene: SceneSpec, index: int, t: float) -> list[WheelCircle]:
    """Exact 3D tyre circles (rear, front; base_link of the ego at time t) of one cyclist: the
    geometry the renderer draws, without rendering. Ellipse = camera.project_tyre(center,
    normal, radius, tread_width); visibility (occlusion) needs the renderer."""
    ex, ey, eyaw = (float(v[0]) for v in scene.ego_motion.pose(np.array([t])))
    pose, _ = bicycle_pose(scene.cyclists[index], t, ex, ey, eyaw)
    return wheel_circles(scene.cyclists[index].bike, pose, index)


def object_draw_order(projected: list[Projected]) -> list[Projected]:
    """One object's projected primitives far to near; the parts of a wheel (same group) take its
    hub's depth and keep their `order` (spokes, rim, tyre, hub), so they are drawn together."""
    group_depth = {pr.group: pr.depth for pr in projected
                   if pr.group is not None and pr.order == 3}
    for pr in projected:
        if pr.group is not None and pr.group in group_depth:
            pr.depth = group_depth[pr.group]
    return sorted(projected, key=lambda pr: (-pr.depth, pr.order))


@functools.lru_cache(maxsize=4)
def _ground_hits(camera: CameraModel) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Road hit point (base_link) of every pixel's ray, per camera (shared by sequences)."""
    h, w = camera.height, camera.width
    vv, uu = np.mgrid[0:h, 0:w].astype(np.float64)
    pts, hits = camera.pixel_to_plane(np.stack([uu.ravel(), vv.ravel()], axis=1))
    dist = np.hypot(pts[:, 0] - camera.x, pts[:, 1] - camera.y)
    for a in (pts, hits, dist):
        a.setflags(write=False)
    return pts, hits, dist


class SequenceRenderer:
    """Renders the frames of one SceneSpec; all randomness comes from the given seed."""

    def __init__(self, scene: SceneSpec, camera: CameraModel, seed: int,
                 backgrounds: list[Path] | None = None) -> None:
        self.scene = scene
        self.camera = camera
        rng = np.random.default_rng([seed, 7])
        self.rng_frame_seed = int(rng.integers(2 ** 31))
        self.lighting = sample_lighting(rng)
        self.effects = sample_effects(rng, self.lighting, camera.width)
        w, h = camera.width, camera.height
        ego = scene.ego_motion
        s_far = ego.speed * scene.duration + 160.0
        self.s_range = (-25.0, s_far)
        res = 0.03 if w >= 1800 else (0.045 if w >= 900 else 0.06)
        # Long sequences: coarser texels so the texture stays under ~12000 rows (~70 MB).
        res = max(res, (self.s_range[1] - self.s_range[0]) / 12000.0)
        self.texture = build_road_texture(rng, scene.road, self.s_range, resolution=res)
        self.static = build_static_scene(rng, scene, self.lighting, (-10.0, s_far - 20.0))
        self.traffic = sample_traffic(rng, scene, self._cyclist_road_points)
        if backgrounds:
            # A photo has its own buildings and trees: keep only the small street furniture.
            self.static.objects = [o for o in self.static.objects
                                   if o.name in ('sign', 'pole', 'bollard', 'car')]
        # Ground pixels: base_link hit points of the rays (fixed while the camera rides along).
        pts, hits, dist = _ground_hits(camera)
        ground = hits & (dist < 400.0)
        self.ground = ground.reshape(h, w)
        self.ground_u8 = self.ground.astype(np.uint8)
        self.ground_index = np.flatnonzero(ground)
        self.ground_xy = (pts[ground, 0].astype(np.float64), pts[ground, 1].astype(np.float64))
        self.map_template = np.full((h, w), -10.0, np.float32)
        fog_distance = float(rng.uniform(120, 400) if not self.lighting.overcast
                             else rng.uniform(50, 200))
        self.fog_distance = fog_distance
        dist_img = np.where(ground, dist, 1e6).reshape(h, w)
        self.haze = (1.0 - np.exp(-dist_img / fog_distance)).astype(np.float32)
        self.clear_weight = (1.0 - self.haze).astype(np.float32)
        # Far texture from the blurred copy: texel footprint grows with distance.
        self.far_weight = np.clip((dist_img - 15.0) / 40.0, 0, 1).astype(np.float32)
        self.near_weight = (1.0 - self.far_weight).astype(np.float32)
        # Horizon row at the image centre column.
        horizon_rows = np.where(self.ground.any(axis=0), np.argmax(self.ground, axis=0), h)
        self.horizon_row = float(np.median(horizon_rows))
        yaw_total = abs(ego.yaw_rate) * scene.duration
        self.pano_margin = int(camera.fx * (yaw_total + 0.05)) + 8
        self.sky = build_sky_panorama(rng, w + 2 * self.pano_margin, h, self.horizon_row,
                                      self.lighting)
        self.haze_color = np.mean(self.sky[max(int(self.horizon_row) - 3, 0):
                                           max(int(self.horizon_row), 1)], axis=(0, 1))
        self.haze_image = np.empty((h, w, 3), np.uint8)
        self.haze_image[:] = np.clip(self.haze_color, 0, 255).astype(np.uint8)
        self.photo = None
        if backgrounds:
            self.photo = self._load_photo(rng, backgrounds)
        self.hood = self._hood(rng)
        self.noise = (rng.standard_normal((h + 32, w + 32, 3)) * self.effects.noise_sigma
                      ).astype(np.float32)
        yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
        r2 = ((xx - w / 2) / (w / 2)) ** 2 + ((yy - h / 2) / (h / 2)) ** 2
        self.vignette = (1.0 - self.effects.vignette * r2 / 2.0)[:, :, None].astype(np.float32)
        gamma = self.effects.gamma
        self.luts = [np.clip(255.0 * (np.arange(256) / 255.0 * g) ** (1.0 / gamma), 0, 255
                             ).astype(np.uint8) for g in self.effects.gain]
        self.sun_dir = self.lighting.to_sun

    def _cyclist_road_points(self, t: np.ndarray) -> np.ndarray:
        """(cyclists * 3, T, 2) road coordinates of every cyclist's contacts and midpoint."""
        out = []
        curvature = self.scene.road.curvature
        for cyc in self.scene.cyclists:
            rear, front = cyc.motion.contacts(t)
            for p in (rear, front, 0.5 * (rear + front)):
                sd = world_to_road(p[:, 0], p[:, 1], curvature)
                out.append(np.stack(sd, axis=-1))
        return np.array(out).reshape(-1, len(t), 2) if out else np.zeros((0, len(t), 2))

    def _hood(self, rng: np.random.Generator) -> list[Projected]:
        """The ego's bonnet along the bottom edge (TDCB frames show it), sometimes with a round
        badge; image-space polygons drawn last, so they also occlude in the ground truth."""
        if rng.random() < 0.4:
            return []
        w, h = self.camera.width, self.camera.height
        top = h * rng.uniform(0.94, 0.985)  # bonnet edge at the image centre
        droop = h * rng.uniform(0.01, 0.05)  # how far it falls toward the image corners
        xs = np.linspace(-1.0, w, 48)
        ys = top + droop * ((xs - w / 2) / (w / 2)) ** 2
        contour = np.concatenate([np.stack([xs, ys], 1), [[w, h + 1.0], [-1.0, h + 1.0]]])
        grey = float(rng.uniform(15, 80))
        colour = tuple(int(grey * g) for g in rng.uniform(0.85, 1.15, 3))
        items = [Projected('poly', [contour], colour, OBJECT, 0.0, 0.0,
                           (-1.0, float(ys.min()), float(w), float(h + 1)), None, HOOD_OWNER)]
        if rng.random() < 0.5:  # a round badge standing on the bonnet: ring and three spokes
            r = h * rng.uniform(0.03, 0.05)
            cx = w / 2 + rng.uniform(-0.05, 0.05) * w
            cy = top - r * 0.9
            t = np.linspace(0.0, 2 * np.pi, 64, endpoint=False)
            ring = np.stack([cx + r * np.cos(t), cy + r * np.sin(t)], 1)
            inner = np.stack([cx + 0.85 * r * np.cos(t), cy + 0.85 * r * np.sin(t)], 1)
            metal = tuple(int(v) for v in np.full(3, rng.uniform(120, 210)))
            box = (cx - r, cy - r, cx + r, cy + r)
            items.append(Projected('poly', [ring, inner], metal, OBJECT, 0.0, 0.0, box, None,
                                   HOOD_OWNER))
            for a in (-np.pi / 2, np.pi / 6, 5 * np.pi / 6):
                tip = [cx + 0.85 * r * np.cos(a), cy + 0.85 * r * np.sin(a)]
                side = [[cx + 0.15 * r * np.cos(a + s_), cy + 0.15 * r * np.sin(a + s_)]
                        for s_ in (np.pi / 2, -np.pi / 2)]
                items.append(Projected('poly', [np.array([tip, side[0], [cx, cy], side[1]])],
                                       metal, OBJECT, 0.0, 0.0, box, None, HOOD_OWNER))
        return items

    # ------------------------------------------------------------ background

    def _load_photo(self, rng: np.random.Generator, files: list[Path]) -> np.ndarray:
        path = files[int(rng.integers(len(files)))]
        img = cv2.imread(str(path), cv2.IMREAD_COLOR)
        if img is None:
            raise ValueError(f'{path}: not a readable background image')
        if rng.random() < 0.5:
            img = img[:, ::-1]
        h, w = img.shape[:2]
        aspect = self.camera.width / self.camera.height
        cw = int(min(w, h * aspect) * rng.uniform(0.7, 1.0))
        ch = int(cw / aspect)
        x0 = int(rng.integers(0, max(w - cw, 0) + 1))
        # Dash-camera photos have their horizon at about 55-62 % of the height: crop so it lands
        # on this camera's horizon row, so cyclists stand on the photo's road.
        photo_horizon = h * rng.uniform(0.55, 0.62)
        y0 = int(round(photo_horizon - self.horizon_row * ch / self.camera.height))
        y0 = int(np.clip(y0, 0, max(h - ch, 0)))
        crop = np.ascontiguousarray(img[y0:y0 + ch, x0:x0 + cw])
        return cv2.resize(crop, (self.camera.width, self.camera.height),
                          interpolation=cv2.INTER_AREA)

    def _background(self, t: float, ex: float, ey: float, eyaw: float) -> np.ndarray:
        cam = self.camera
        w, h = cam.width, cam.height
        if self.photo is not None:
            # Slow zoom toward the horizon point: the road seems to come closer.
            zoom = 1.0 + 0.012 * self.scene.ego_motion.speed * t
            m = cv2.getRotationMatrix2D((cam.cx, self.horizon_row), 0.0, zoom)
            return cv2.warpAffine(self.photo, m, (w, h), borderMode=cv2.BORDER_REFLECT)
        col0 = int(round(self.pano_margin - cam.fx * eyaw))
        col0 = int(np.clip(col0, 0, self.sky.shape[1] - w))
        image = np.ascontiguousarray(self.sky[:, col0:col0 + w])
        c, s = math.cos(eyaw), math.sin(eyaw)
        gx, gy = self.ground_xy
        wx = ex + c * gx - s * gy
        wy = ey + s * gx + c * gy
        road_s, road_d = world_to_road(wx, wy, self.scene.road.curvature)
        tex = self.texture
        map_x = self.map_template.copy()
        map_y = self.map_template.copy()
        map_x.flat[self.ground_index] = (road_d - tex.d0) / tex.resolution
        map_y.flat[self.ground_index] = (road_s - tex.s0) / tex.resolution
        border = self.haze_color.tolist()
        near = cv2.remap(tex.image, map_x, map_y, cv2.INTER_LINEAR,
                         borderMode=cv2.BORDER_CONSTANT, borderValue=border)
        far = cv2.remap(tex.blurred, map_x, map_y, cv2.INTER_LINEAR,
                        borderMode=cv2.BORDER_CONSTANT, borderValue=border)
        ground_img = cv2.blendLinear(near, far, self.near_weight, self.far_weight)
        ground_img = cv2.blendLinear(ground_img, self.haze_image, self.clear_weight, self.haze)
        cv2.copyTo(ground_img, self.ground_u8, image)
        return image

    # ------------------------------------------------------------ objects

    def _cyclist_primitives(self, t: float, ex: float, ey: float, eyaw: float
                            ) -> tuple[list[list[Primitive]], list[list], list[dict]]:
        cam = self.camera
        prims_all, wheels_all, states = [], [], []
        light = self.lighting.ambient + (1 - self.lighting.ambient) * 0.6
        for k, cyc in enumerate(self.scene.cyclists):
            pose, st = bicycle_pose(cyc, t, ex, ey, eyaw)
            mid_b = world_to_base(np.array([[st['x'], st['y']]]), ex, ey, eyaw)[0]
            R = cyc.bike.wheel_diameter / 2
            depth = max(float(np.hypot(mid_b[0] - cam.x, mid_b[1] - cam.y)), 0.5)
            n = circle_n_for(cam.fx * R / depth)
            spoke_px = 2.0 * cam.fx * 0.0012 / depth
            spoke_alpha = float(np.clip(spoke_px * 2.5, 0.25, 1.0)) if cam.fx * R / depth > 8 \
                else 0.0
            prims, wheels = bicycle_primitives(cyc.bike, pose, k, light, n, spoke_alpha)
            prims_all.append(prims)
            wheels_all.append(wheels)
            c, s = math.cos(eyaw), math.sin(eyaw)
            states.append({'x': float(mid_b[0]), 'y': float(mid_b[1]),
                           'vx': c * st['vx'] + s * st['vy'], 'vy': -s * st['vx'] + c * st['vy'],
                           'heading': float(np.angle(np.exp(1j * (st['heading'] - eyaw)))),
                           'speed': st['speed'], 'lean': st['lean']})
        return prims_all, wheels_all, states

    def _static_to_base(self, ex: float, ey: float, eyaw: float) -> list[tuple[float, list]]:
        out = []
        c, s = math.cos(eyaw), math.sin(eyaw)
        rot = np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])
        off = np.array([ex, ey, 0.0])
        cam = self.camera
        rot_opt = cam.rotation_base_from_optical
        tan_x = max(cam.cx, cam.width - cam.cx) / cam.fx
        tan_y = max(cam.cy, cam.height - cam.cy) / cam.fy
        for obj in self.static.objects:
            cb = world_to_base(obj.center.reshape(1, 2), ex, ey, eyaw)[0]
            # View culling with the object's bounding sphere (for speed only).
            pc = (np.array([cb[0], cb[1], obj.radius / 2]) - cam.position) @ rot_opt
            r = obj.radius
            if pc[2] + r < NEAR:
                continue
            zc = max(pc[2], 1e-3)
            if pc[2] > r and ((abs(pc[0]) - r * 1.5) / zc > tan_x * 1.05
                              or (abs(pc[1]) - r * 1.5) / zc > tan_y * 1.05):
                continue
            prims = []
            for p in obj.primitives:
                pts = [(q - off) @ rot.T for q in p.points]
                prims.append(Primitive(p.kind, pts, p.color, p.part, p.radius, p.min_px,
                                       p.casts_shadow, group=p.group, order=p.order,
                                       holes=p.holes))
            out.append((float(np.hypot(cb[0] - self.camera.x, cb[1] - self.camera.y)), prims))
        return out

    def _traffic_to_base(self, t: float, ex: float, ey: float, eyaw: float
                         ) -> list[tuple[float, list]]:
        out = []
        c, s = math.cos(eyaw), math.sin(eyaw)
        rot = np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])
        off = np.array([ex, ey, 0.0])
        for car in self.traffic:
            prims, centre = car_primitives(car.look, self.scene.road, self.lighting,
                                           float(car.s_at(t)), car.d, reverse=car.speed < 0)
            cb = world_to_base(centre.reshape(1, 2), ex, ey, eyaw)[0]
            if cb[0] < self.camera.x + 1.0 or cb[0] > 250.0:
                continue  # beside or behind the camera, or too far to matter
            moved = [Primitive(p.kind, [(q - off) @ rot.T for q in p.points], p.color, p.part,
                               p.radius, p.min_px, p.casts_shadow) for p in prims]
            out.append((float(np.hypot(cb[0] - self.camera.x, cb[1] - self.camera.y)), moved))
        return out

    def _shadow_of(self, prim: Primitive) -> Primitive:
        """The primitive's shadow on the road: its points moved along the sun's rays to z = 0."""
        sun = self.sun_dir
        if prim.kind == 'sphere':
            # A ball's shadow is an ellipse stretched along the sun's azimuth.
            c = prim.points[0].reshape(3)
            cg = c - (c[2] / sun[2]) * sun
            along = np.array([sun[0], sun[1], 0.0])
            along /= max(np.linalg.norm(along), 1e-9)
            across = np.array([-along[1], along[0], 0.0])
            t = np.linspace(0.0, 2 * np.pi, 24, endpoint=False)[:, None]
            pts = cg + prim.radius * (np.cos(t) * across + np.sin(t) * along / sun[2])
            return Primitive('poly', [pts], (255,), prim.part)
        pts = []
        for q in prim.points:
            q = np.asarray(q, dtype=float)
            pts.append(q - (q[:, 2:3] / sun[2]) * sun[None, :])
        if prim.kind in ('tube', 'segments'):
            return Primitive(prim.kind, pts, (255,), prim.part, prim.radius)
        return Primitive('poly', pts, (255,), prim.part, holes=prim.holes)

    # ------------------------------------------------------------ frame

    def render(self, index: int) -> RenderedFrame:
        scene, cam = self.scene, self.camera
        w, h = cam.width, cam.height
        t = index / scene.fps
        ex_a, ey_a, eyaw_a = scene.ego_motion.pose(np.array([t]))
        ex, ey, eyaw = float(ex_a[0]), float(ey_a[0]), float(eyaw_a[0])
        frng = np.random.default_rng([self.rng_frame_seed, index])
        image = self._background(t, ex, ey, eyaw)

        cyc_prims, cyc_wheels, states = self._cyclist_primitives(t, ex, ey, eyaw)
        objects: list[tuple[float, int, list[Primitive]]] = []
        for dist, prims in self._static_to_base(ex, ey, eyaw):
            objects.append((dist, -1, prims))
        for dist, prims in self._traffic_to_base(t, ex, ey, eyaw):
            objects.append((dist, -2, prims))
        for k, prims in enumerate(cyc_prims):
            st = states[k]
            objects.append((float(np.hypot(st['x'] - cam.x, st['y'] - cam.y)), k, prims))
        objects.sort(key=lambda o: -o[0])

        # Cast shadows onto the ground (drawn before any object).
        shadow = np.zeros((h, w), np.uint8)
        for _dist, _owner, prims in objects:
            for p in prims:
                if p.casts_shadow:
                    pr = project_primitive(cam, self._shadow_of(p))
                    if pr is not None and bbox_intersects(pr.bbox, (0, 0, w, h)):
                        rasterize(shadow, pr, color=255)
        if shadow.any():
            # Soft penumbra, and shadows fall on the road only.
            shadow = cv2.GaussianBlur(shadow, (0, 0), max(w / 1024.0, 0.5))
            shadow &= self.ground_u8 * 255
            keep = (255 - shadow.astype(np.float32) * self.lighting.shadow_strength)
            image = cv2.multiply(image, cv2.merge([keep.astype(np.uint8)] * 3), scale=1 / 255.0)

        # Painter's algorithm.
        order: list[Projected] = []
        for _dist, owner, prims in objects:
            projected = []
            for p in prims:
                pr = project_primitive(cam, p, owner)
                if pr is not None and bbox_intersects(pr.bbox, (-w, -h, 2 * w, 2 * h)):
                    projected.append(pr)
            order.extend(object_draw_order(projected))
        order.extend(self.hood)  # the ego's bonnet hides the bottom of the view
        haze = self.haze_color
        for pr in order:
            if bbox_intersects(pr.bbox, (0, 0, w, h)):
                if pr.owner != HOOD_OWNER:
                    # Atmospheric perspective: far things fade toward the haze colour.
                    f = 1.0 - math.exp(-pr.depth / self.fog_distance)
                    pr.color = tuple(int(c * (1 - f) + hc * f) for c, hc in zip(pr.color, haze))
                rasterize(image, pr)

        truth_wheels = self._wheel_truth(order, cyc_wheels)
        boxes = self._boxes(order)
        cyclists = [CyclistTruth(trackid=c.trackid, x=st['x'], y=st['y'], vx=st['vx'],
                                 vy=st['vy'], heading=st['heading'], speed=st['speed'],
                                 wheel_diameter=c.bike.wheel_diameter, wheelbase=c.bike.wheelbase,
                                 lean=st['lean'])
                    for c, st in zip(scene.cyclists, states)]
        ego = EgoTruth(x=ex, y=ey, yaw=eyaw, speed=scene.ego_motion.speed,
                       yaw_rate=scene.ego_motion.yaw_rate)
        image = self._camera_effects(image, frng)
        truth = FrameTruth(frame=index, time=t, ego=ego, cyclists=cyclists, wheels=truth_wheels)
        return RenderedFrame(image=image, truth=truth, boxes=boxes)

    # ------------------------------------------------------------ truth

    def _wheel_truth(self, order: list[Projected], cyc_wheels: list[list]) -> list[WheelTruth]:
        cam = self.camera
        w, h = cam.width, cam.height
        position = {pr.wheel_key: i for i, pr in enumerate(order) if pr.wheel_key is not None}
        out = []
        for k, wheels in enumerate(cyc_wheels):
            trackid = self.scene.cyclists[k].trackid
            for wheel in wheels:
                ellipse = cam.project_tyre(wheel.center, wheel.normal, wheel.radius,
                                           wheel.tread_width)
                if ellipse is None:
                    continue
                x0, y0, x1, y1 = ellipse_bounding_box(ellipse)
                if x1 < 0 or y1 < 0 or x0 > w - 1 or y0 > h - 1:
                    continue
                vis = self._visible_fraction(order, position.get(wheel.key), wheel, k)
                out.append(WheelTruth(trackid=trackid,
                                      wheel=WHEEL_REAR if wheel.key[1] == 0 else WHEEL_FRONT,
                                      ellipse=ellipse, visible_fraction=vis))
        return out

    def _visible_fraction(self, order: list[Projected], pos: int | None, wheel, k: int) -> float:
        cam = self.camera
        w, h = cam.width, cam.height
        uv, front = cam.project(wheel.contour)
        if not front.all():
            return 0.0
        closed = np.vstack([uv, uv[:1]])
        seg = np.hypot(*np.diff(closed, axis=0).T)
        weight = 0.5 * (seg + np.roll(seg, 1))  # arc length around each contour point
        inside = (uv[:, 0] >= 0) & (uv[:, 0] <= w - 1) & (uv[:, 1] >= 0) & (uv[:, 1] <= h - 1)
        visible = inside.copy()
        if pos is not None and inside.any():
            x0 = int(max(math.floor(uv[inside, 0].min()) - 1, 0))
            y0 = int(max(math.floor(uv[inside, 1].min()) - 1, 0))
            x1 = int(min(math.ceil(uv[inside, 0].max()) + 2, w))
            y1 = int(min(math.ceil(uv[inside, 1].max()) + 2, h))
            roi = (x0, y0, x1, y1)
            mask = np.zeros((y1 - y0, x1 - x0), np.uint8)
            for pr in order[pos + 1:]:
                # Everything drawn after the tyre covers it, the cyclist's own rider, frame and
                # other wheel included; only this wheel's own later parts (sidewall band, hub)
                # lie inside its outer contour and are skipped.
                if pr.owner == k and pr.group == wheel.key[1]:
                    continue
                if bbox_intersects(pr.bbox, roi):
                    rasterize(mask, pr, color=255, offset=(x0, y0))
            if mask.any():
                px = np.clip(np.round(uv[:, 0]).astype(int) - x0, 0, mask.shape[1] - 1)
                py = np.clip(np.round(uv[:, 1]).astype(int) - y0, 0, mask.shape[0] - 1)
                visible &= mask[py, px] < HIDDEN_COVERAGE
        total = float(weight.sum())
        return float(weight[visible].sum() / total) if total > 0 else 0.0

    def _boxes(self, order: list[Projected]) -> list[CyclistBox]:
        cam = self.camera
        w, h = cam.width, cam.height
        boxes = []
        for k, cyc in enumerate(self.scene.cyclists):
            idx = [i for i, pr in enumerate(order) if pr.owner == k]
            if not idx:
                continue
            bbs = np.array([order[i].bbox for i in idx])
            x0, y0 = bbs[:, 0].min(), bbs[:, 1].min()
            x1, y1 = bbs[:, 2].max(), bbs[:, 3].max()
            cx0, cy0 = max(x0, 0.0), max(y0, 0.0)
            cx1, cy1 = min(x1, w - 1.0), min(y1, h - 1.0)
            if cx1 - cx0 < 1.0 or cy1 - cy0 < 1.0:
                continue
            out_of_image = x0 < -0.5 or y0 < -0.5 or x1 > w - 0.5 or y1 > h - 0.5
            bx0, by0 = int(math.floor(cx0)), int(math.floor(cy0))
            bx1, by1 = int(math.ceil(cx1)), int(math.ceil(cy1))
            roi = (bx0, by0, bx1 + 1, by1 + 1)
            own = np.zeros((by1 - by0 + 1, bx1 - bx0 + 1), np.uint8)
            occ = np.zeros_like(own)
            last = idx[-1]
            for i in idx:
                rasterize(own, order[i], color=255, offset=(bx0, by0), antialias=False)
            for pr in order[last + 1:]:
                if pr.owner != k and bbox_intersects(pr.bbox, roi):
                    rasterize(occ, pr, color=255, offset=(bx0, by0), antialias=False)
            own_px = int(np.count_nonzero(own))
            if own_px == 0:
                continue
            occluded = float(np.count_nonzero(own & occ)) / own_px
            if occluded >= 0.999:
                continue
            boxes.append(CyclistBox(trackid=cyc.trackid, box=(bx0, by0, bx1, by1),
                                    out_of_image=bool(out_of_image), occluded=occluded))
        return boxes

    # ------------------------------------------------------------ camera effects

    def _camera_effects(self, image: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        eff = self.effects
        h, w = image.shape[:2]
        img = np.stack([cv2.LUT(image[:, :, c], self.luts[c]) for c in range(3)], axis=2)
        if eff.saturation < 0.98:
            grey = cv2.cvtColor(cv2.cvtColor(img, cv2.COLOR_BGR2GRAY), cv2.COLOR_GRAY2BGR)
            img = cv2.addWeighted(img, eff.saturation, grey, 1.0 - eff.saturation, 0.0)
        if eff.blur_length >= 1.0:
            n = int(math.ceil(eff.blur_length)) | 1
            k = np.zeros((n, n), np.float32)
            c = n // 2
            dx, dy = math.cos(eff.blur_angle), math.sin(eff.blur_angle)
            cv2.line(k, (int(round(c - dx * c)), int(round(c - dy * c))),
                     (int(round(c + dx * c)), int(round(c + dy * c))), 1.0, 1, cv2.LINE_AA)
            img = cv2.filter2D(img, -1, k / k.sum())
        if eff.defocus > 0.3:
            img = cv2.GaussianBlur(img, (0, 0), eff.defocus)
        oy, ox = int(rng.integers(0, 32)), int(rng.integers(0, 32))
        f = img.astype(np.float32) * self.vignette + self.noise[oy:oy + h, ox:ox + w]
        img = np.clip(f, 0, 255).astype(np.uint8)
        if eff.jpeg_quality is not None:
            q = int(np.clip(eff.jpeg_quality + rng.integers(-5, 6), 20, 98))
            ok, buf = cv2.imencode('.jpg', img, [cv2.IMWRITE_JPEG_QUALITY, q])
            if ok:
                img = cv2.imdecode(buf, cv2.IMREAD_COLOR)
        return img


def draw_ground_truth(image: np.ndarray, frame: RenderedFrame | FrameTruth,
                      boxes: list[CyclistBox] | None = None) -> np.ndarray:
    """Overlay: wheel ellipses (front green, rear magenta, thin when mostly hidden), boxes."""
    truth = frame.truth if isinstance(frame, RenderedFrame) else frame
    boxes = frame.boxes if isinstance(frame, RenderedFrame) else (boxes or [])
    out = image.copy()
    scale = max(image.shape[1] / 1024.0, 0.5)
    for wt in truth.wheels:
        e: Ellipse = wt.ellipse
        color = (0, 255, 0) if wt.wheel == WHEEL_FRONT else (255, 0, 255)
        thick = max(int(round(2 * scale)), 1) if wt.visible_fraction >= 0.5 else 1
        draw_ellipse(out, e, color, thick)
    for b in boxes:
        color = (0, 200, 255) if not b.out_of_image else (0, 120, 255)
        cv2.rectangle(out, b.box[:2], b.box[2:], color, max(int(round(scale)), 1))
        label = b.trackid[-3:] + (f' occ{b.occluded:.0%}' if b.occluded > 0.1 else '')
        cv2.putText(out, label, (b.box[0], max(b.box[1] - 3, 10)), cv2.FONT_HERSHEY_SIMPLEX,
                    0.4 * scale, color, 1, cv2.LINE_AA)
    return out
