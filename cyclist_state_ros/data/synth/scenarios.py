"""Scenario sampling: road layout, ego motion and cyclist motions with guaranteed outcomes.

Every scenario is drawn from a seeded numpy Generator and then checked against its outcome:
collision scenarios (crossing_collision, turn_across) must make the cyclist's contact-point segment
enter the ego footprint at 70-85 % of the sequence duration (the start along the path is searched
for it); all other cyclists must stay >= CLEAR_MARGIN from the footprint over the sequence and
CLEAR_HORIZON seconds beyond it, so a predictor's alarm on them is a false alarm. Every cyclist
must also be in the camera's view for at least half of the frames before its collision (or the
sequence end). A draw that fails a check is redrawn (same Generator, so still deterministic).
"""
from __future__ import annotations

from dataclasses import dataclass, field
import math

import numpy as np

from cyclist_state_ros.core.camera import CameraModel
from cyclist_state_ros.core.ego import EgoVehicle
from cyclist_state_ros.data.synth.geometry import (CyclistMotion, CyclistPath, EgoMotion,
                                                   SpeedProfile, cyclist_segment_in_base,
                                                   first_entry_time, min_footprint_distance,
                                                   polyline_from_road, segment_hits_box,
                                                   segment_rect_distance,
                                                   _segment_hits_rect, world_to_base)

SINGLE_SCENARIOS = ('crossing_collision', 'crossing_clear', 'same_direction', 'oncoming',
                    'turn_across', 'kerb_stop')
SCENARIOS = SINGLE_SCENARIOS + ('multi',)
COLLISION_SCENARIOS = ('crossing_collision', 'turn_across')
COLLISION_WINDOW = (0.70, 0.85)  # fraction of the sequence duration
CLEAR_MARGIN = 1.5  # m from the footprint, at all times, for non-colliding cyclists
CLEAR_HORIZON = 2.0  # s beyond the last frame over which the clear margin must also hold
INCH = 0.0254
MIN_COLLISION_DURATION = 1.0  # s: shorter sequences cannot hold a collision scenario
TURN_LEAD_MIN = 2.0  # s from a turn_across cyclist's turn start to the contact


@dataclass(frozen=True)
class RoadLayout:
    """Lateral layout in road coordinates d (m, left positive); the ego lane is centred on 0."""

    lane_width: float
    right_kerb: float  # d of the right kerb (negative)
    left_kerb: float  # d of the left kerb (positive), beyond the oncoming lane
    sidewalk_width: float
    bike_lane: bool  # a marked lane between the ego lane and the right kerb
    curvature: float


@dataclass
class BicycleSpec:
    """Size, colours and rider of one bicycle (all lengths in metres)."""

    wheel_diameter: float  # tyre outer diameter
    wheelbase: float
    tyre_height: float
    rim_depth: float
    spokes: int
    frame_size: float  # seat tube length
    frame_color: tuple[int, int, int]
    tyre_color: tuple[int, int, int]
    rim_color: tuple[int, int, int]
    rider_scale: float
    torso_lean: float  # rad from vertical
    shirt_color: tuple[int, int, int]
    trousers_color: tuple[int, int, int]
    skin_color: tuple[int, int, int]
    helmet_color: tuple[int, int, int] | None
    crank_phase: float
    gear_ratio: float  # crank turns per wheel turn
    head_turn: float  # rad, pose variation
    has_mudguards: bool
    has_basket: bool
    sidewall_color: tuple[int, int, int] | None = None  # tan or reflective band on the tyre


@dataclass
class CyclistSpec:
    trackid: str
    role: str  # the single scenario it was drawn from
    motion: CyclistMotion
    bike: BicycleSpec
    expect_collision: bool
    collision_time: float | None = None


@dataclass
class SceneSpec:
    scenario: str
    seed: int
    fps: float
    frames: int
    ego_motion: EgoMotion
    ego_vehicle: EgoVehicle
    road: RoadLayout
    cyclists: list[CyclistSpec] = field(default_factory=list)

    @property
    def duration(self) -> float:
        return (self.frames - 1) / self.fps

    @property
    def times(self) -> np.ndarray:
        return np.arange(self.frames) / self.fps


class ScenarioError(ValueError):
    """No draw met the scenario's outcome constraints (e.g. a sequence far too short)."""


def _color(rng: np.random.Generator, lo: int = 0, hi: int = 255) -> tuple[int, int, int]:
    return tuple(int(v) for v in rng.integers(lo, hi, size=3))


def sample_bicycle(rng: np.random.Generator) -> BicycleSpec:
    inches = float(rng.choice([20.0, 24.0, 26.0, 27.5, 28.0, 29.0],
                              p=[0.08, 0.10, 0.22, 0.2, 0.25, 0.15]))
    tyre_height = float(rng.uniform(0.03, 0.06))
    # Tyre outer diameter: nominal size (bead seat + tyre) within the 20-29 inch band.
    diameter = float(np.clip(inches * INCH + rng.uniform(-0.01, 0.02), 20 * INCH, 29 * INCH))
    wheelbase = float(np.clip(0.42 * diameter / (0.7) + rng.uniform(0.55, 0.72), 0.85, 1.25))
    skin = [(60, 90, 140), (90, 130, 190), (120, 160, 220), (40, 60, 90), (150, 180, 230)]
    return BicycleSpec(
        wheel_diameter=diameter, wheelbase=wheelbase, tyre_height=tyre_height,
        rim_depth=float(rng.uniform(0.012, 0.04)),
        spokes=int(rng.choice([0, 16, 24, 28, 32, 36], p=[.05, .1, .15, .2, .3, .2])),
        frame_size=float(rng.uniform(0.42, 0.58)) * diameter / 0.7,
        frame_color=_color(rng), tyre_color=_color(rng, 10, 45),
        rim_color=tuple(int(v) for v in np.full(3, rng.integers(20, 200))),
        rider_scale=float(rng.uniform(0.85, 1.1)), torso_lean=float(rng.uniform(0.25, 0.8)),
        shirt_color=_color(rng), trousers_color=_color(rng, 0, 160),
        skin_color=skin[int(rng.integers(len(skin)))],
        helmet_color=_color(rng) if rng.random() < 0.6 else None,
        crank_phase=float(rng.uniform(0, 2 * math.pi)), gear_ratio=float(rng.uniform(0.35, 0.6)),
        head_turn=float(rng.uniform(-0.4, 0.4)), has_mudguards=bool(rng.random() < 0.3),
        has_basket=bool(rng.random() < 0.15),
        sidewall_color=(None if rng.random() < 0.8 else
                        ((90, 150, 190) if rng.random() < 0.6 else (170, 170, 170))))


def sample_road(rng: np.random.Generator, curvature: float) -> RoadLayout:
    lane = float(rng.uniform(3.0, 3.75))
    bike_lane = bool(rng.random() < 0.5)
    # The right kerb stays >= 2.6 m from the ego's centre line so kerb_stop keeps its margin.
    right_shoulder = float(rng.uniform(1.4, 2.2) if bike_lane else rng.uniform(0.6, 1.6))
    right_kerb = -max(lane / 2 + right_shoulder, 2.6 + 0.25)
    left_kerb = lane * 1.5 + float(rng.uniform(0.3, 1.5))
    return RoadLayout(lane_width=lane, right_kerb=right_kerb, left_kerb=left_kerb,
                      sidewalk_width=float(rng.uniform(2.0, 4.5)), bike_lane=bike_lane,
                      curvature=curvature)


def sample_ego(rng: np.random.Generator, scenario: str, speed: float | None,
               yaw_rate: float | str | None) -> EgoMotion:
    if speed is None:
        lo, hi = {'crossing_collision': (6.0, 13.0), 'turn_across': (7.0, 13.0),
                  'same_direction': (4.0, 11.0),
                  'kerb_stop': (5.0, 12.0)}.get(scenario, (5.0, 13.0))
        speed = float(rng.uniform(lo, hi))
    if yaw_rate == 'random':
        # Road radius >= 60 m: gentle bends a cyclist scenario still makes sense on.
        limit = min(0.08, speed / 60.0)
        yaw_rate = float(rng.uniform(-limit, limit)) if rng.random() < 0.6 else 0.0
    yaw_rate = 0.0 if yaw_rate is None else float(yaw_rate)
    if speed > 0 and abs(yaw_rate / speed) > 1 / 25.0:
        raise ValueError(f'ego yaw rate {yaw_rate} rad/s at {speed} m/s is a curve of radius '
                         f'{speed / abs(yaw_rate):.1f} m; the renderer needs >= 25 m')
    return EgoMotion(speed=float(speed), yaw_rate=yaw_rate)


def _weave(rng: np.random.Generator, n_points: np.ndarray) -> np.ndarray:
    """Small lateral wobble of a riding cyclist (m) at the given arc lengths."""
    amp = rng.uniform(0.0, 0.15)
    period = rng.uniform(4.0, 12.0)
    return amp * np.sin(2 * math.pi * n_points / period + rng.uniform(0, 2 * math.pi))


def _straight_path(rng: np.random.Generator, start_sd: tuple[float, float], heading: float,
                   length: float, road: RoadLayout, weave: bool = True) -> CyclistPath:
    """Path in road coordinates from start along a road-relative heading, mapped to world."""
    u = np.linspace(0.0, length, max(int(length / 0.25), 3))
    lateral = _weave(rng, u) if weave else np.zeros_like(u)
    s = start_sd[0] + u * math.cos(heading) - lateral * math.sin(heading)
    d = start_sd[1] + u * math.sin(heading) + lateral * math.cos(heading)
    return CyclistPath(polyline_from_road(np.stack([s, d], axis=1), road.curvature))


def _turn_path(start_sd: tuple[float, float], heading: float, straight: float, radius: float,
               turn: float, after: float, road: RoadLayout) -> CyclistPath:
    """Straight, then a circular turn by `turn` rad (positive = left), then straight."""
    pts = []
    s0, d0 = start_sd
    u = np.linspace(0.0, straight, max(int(straight / 0.25), 3))
    pts.append(np.stack([s0 + u * math.cos(heading), d0 + u * math.sin(heading)], axis=1))
    s1, d1 = pts[-1][-1]
    sign = math.copysign(1.0, turn)
    cx = s1 - sign * radius * math.sin(heading)
    cy = d1 + sign * radius * math.cos(heading)
    phis = np.linspace(0.0, abs(turn), max(int(radius * abs(turn) / 0.1), 8))[1:]
    ang0 = heading - sign * math.pi / 2
    arc = np.stack([cx + radius * np.cos(ang0 + sign * phis),
                    cy + radius * np.sin(ang0 + sign * phis)], axis=1)
    pts.append(arc)
    h2 = heading + turn
    s2, d2 = arc[-1]
    u = np.linspace(0.0, after, max(int(after / 0.25), 3))[1:]
    pts.append(np.stack([s2 + u * math.cos(h2), d2 + u * math.sin(h2)], axis=1))
    return CyclistPath(polyline_from_road(np.concatenate(pts), road.curvature))


def _entry_times(path: CyclistPath, wheelbase: float, speed: float, offsets: np.ndarray,
                 ego_motion: EgoMotion, ego: EgoVehicle, t_end: float,
                 dt: float = 0.02) -> np.ndarray:
    """Coarse first-entry time for each start offset u0 at constant speed (nan: no entry)."""
    t = np.arange(0.0, t_end + dt, dt)
    u = offsets[:, None] + speed * t[None, :]
    half = wheelbase / 2
    rx, ry, _ = path.at(u - half)
    fx, fy, _ = path.at(u + half)
    ex, ey, eyaw = ego_motion.pose(t)
    p = world_to_base(np.stack([rx, ry], -1), ex, ey, eyaw)
    q = world_to_base(np.stack([fx, fy], -1), ex, ey, eyaw)
    hits = _segment_hits_rect(p, q, ego)
    first = np.where(hits.any(axis=1), t[np.argmax(hits, axis=1)], np.nan)
    return first


def _visible_fraction_of_frames(motion: CyclistMotion, scene_times: np.ndarray,
                                ego_motion: EgoMotion, camera: CameraModel) -> float:
    if len(scene_times) == 0:
        return 0.0
    rear, front = motion.contacts(scene_times)
    ex, ey, eyaw = ego_motion.pose(scene_times)
    pts = []
    for p in (rear, front):
        b = world_to_base(p, ex, ey, eyaw)
        for z in (0.0, 1.0, 1.6):
            pts.append(np.concatenate([b, np.full((len(b), 1), z)], axis=1))
    visible = np.zeros(len(scene_times), dtype=bool)
    for pt in pts:
        uv, front_ok = camera.project(pt)
        depth = camera.base_to_optical(pt)[:, 2]
        visible |= (front_ok & (depth > 1.0) & (depth < 70.0) & (uv[:, 0] >= 0)
                    & (uv[:, 0] < camera.width) & (uv[:, 1] >= 0) & (uv[:, 1] < camera.height))
    return float(visible.mean())


def _fit_collision(rng, path: CyclistPath, bike: BicycleSpec, speed: float, u_hint: float,
                   ego_motion: EgoMotion, ego: EgoVehicle, duration: float) -> float | None:
    """A start offset u0 whose entry time lies in the collision window, or None."""
    lo, hi = COLLISION_WINDOW[0] * duration, COLLISION_WINDOW[1] * duration
    target = rng.uniform(lo + 0.1 * (hi - lo), hi - 0.1 * (hi - lo))
    offsets = u_hint + np.linspace(-speed * duration, speed * duration, 241)
    first = _entry_times(path, bike.wheelbase, speed, offsets, ego_motion, ego, duration)
    ok = np.isfinite(first)
    if not ok.any():
        return None
    best = int(np.nanargmin(np.where(ok, np.abs(first - target), np.nan)))
    # Fine search around the best coarse offset.
    step = offsets[1] - offsets[0]
    fine = offsets[best] + np.linspace(-step, step, 41)
    first = _entry_times(path, bike.wheelbase, speed, fine, ego_motion, ego, duration, dt=0.005)
    ok = np.isfinite(first) & (first >= lo) & (first <= hi)
    if not ok.any():
        return None
    return float(fine[int(np.nanargmin(np.where(ok, np.abs(first - target), np.nan)))])


def _fit_turn_collision(rng, path: CyclistPath, bike: BicycleSpec, speed: float, u_hint: float,
                        straight: float, lead: float, ego_motion: EgoMotion, ego: EgoVehicle,
                        duration: float) -> float | None:
    """A turn_across start offset u0 whose contact lies in the collision window and comes
    >= TURN_LEAD_MIN s (as near `lead` s as the geometry allows) after the front wheel reaches
    the turn (path length `straight`)."""
    lo, hi = COLLISION_WINDOW[0] * duration, COLLISION_WINDOW[1] * duration
    best = None
    for span, dt in ((speed * duration, 0.02), (None, 0.005)):
        if span is None:  # fine search around the best coarse offset
            step = offsets[1] - offsets[0]
            offsets = best + np.linspace(-step, step, 41)
        else:
            offsets = u_hint + np.linspace(-span, span, 241)
        first = _entry_times(path, bike.wheelbase, speed, offsets, ego_motion, ego, duration,
                             dt=dt)
        tau = first - (straight - bike.wheelbase / 2 - offsets) / speed
        # + 10 ms: the coarse entry time may be a step late against the exact one.
        ok = (np.isfinite(first) & (tau >= TURN_LEAD_MIN + 0.01)
              & (first >= (lo if span is None else 0.0)) & (first <= hi))
        if not ok.any():
            return None
        best = float(offsets[int(np.nanargmin(np.where(ok, np.abs(tau - lead), np.nan)))])
    return best

def _draw_cyclist(rng: np.random.Generator, role: str, road: RoadLayout, ego_motion: EgoMotion,
                  ego: EgoVehicle, duration: float) -> tuple[CyclistMotion, BicycleSpec] | None:
    """One attempt at a cyclist of the given role; None when the draw cannot meet its outcome."""
    bike = sample_bicycle(rng)
    v_e = ego_motion.speed
    # Clear scenes are laid out as if the sequence lasted >= 4 s, so short clips (even single
    # training frames) are snippets of a plausible encounter.
    layout = duration if role in COLLISION_SCENARIOS else max(duration, 4.0)
    if role in ('crossing_collision', 'crossing_clear'):
        from_right = rng.random() < 0.5
        # Road-relative heading: 90 deg is straight across; > 90 deg leans toward the car, which
        # keeps the cyclist in the camera's view on a collision course.
        cross = math.radians(rng.uniform(70.0, 135.0))
        heading = cross if from_right else -cross
        speed = float(rng.uniform(2.5, 6.5))
        t_meet = rng.uniform(*COLLISION_WINDOW) * layout
        s_x = v_e * t_meet + ego.x_front + rng.uniform(-0.5, 1.5)
        back = 25.0
        start = (s_x - back * math.cos(heading), -back * math.sin(heading))
        path = _straight_path(rng, start, heading, 2 * back, road)
        u_hint = back - speed * t_meet
        if role == 'crossing_collision':
            u0 = _fit_collision(rng, path, bike, speed, u_hint, ego_motion, ego, duration)
            if u0 is None:
                return None
        else:
            # Crosses the ego's path 1.5-3.5 s before or after the car gets there.
            gap = rng.uniform(1.5, 3.5) * (1 if rng.random() < 0.6 else -1)
            u0 = u_hint + gap * speed
        return CyclistMotion(path, SpeedProfile(u0=u0, speed=speed), bike.wheelbase), bike
    if role == 'same_direction':
        speed = float(rng.uniform(3.0, 7.0))
        if rng.random() < 0.6:  # beside the lane: overtaken or riding along
            d0 = rng.uniform(-3.3, -2.5)  # bike lane, shoulder or sidewalk
            s0 = rng.uniform(6.0, 35.0)
        else:  # ahead in the lane, the car following no faster than the cyclist
            d0 = rng.uniform(-0.6, 0.6)
            s0 = rng.uniform(10.0, 30.0)
            speed = max(speed, v_e + rng.uniform(0.0, 1.5))
            if speed > 9.0:
                return None
        path = _straight_path(rng, (s0, d0), 0.0, speed * (layout + 10) + 20, road)
        return CyclistMotion(path, SpeedProfile(u0=1.0, speed=speed), bike.wheelbase), bike
    if role == 'oncoming':
        speed = float(rng.uniform(3.0, 7.0))
        d0 = rng.uniform(2.6, max(2.7, road.lane_width * 1.4))
        s0 = (v_e + speed) * layout * rng.uniform(0.5, 1.2) + rng.uniform(10, 25)
        length = speed * (layout + 10) + 20
        path = _straight_path(rng, (s0, d0), math.pi, length, road)
        return CyclistMotion(path, SpeedProfile(u0=1.0, speed=speed), bike.wheelbase), bike
    if role == 'turn_across':
        # A cyclist who turns across the car's path early enough to be acted on: the turn starts
        # >= TURN_LEAD_MIN s before contact (the car then still >= 15 m away), at a turning
        # speed of 3-4.5 m/s on a 7-12 m radius (lateral acceleration <= 3 m/s^2, a lean of
        # <= 17 deg). Riders this close to the car's path who turn later are unwarnable.
        speed = float(rng.uniform(3.0, 4.5))
        radius = float(rng.uniform(7.0, 12.0))
        if rng.random() < 0.6:  # same direction on the right, turning left across the car's lane
            d0 = rng.uniform(max(road.right_kerb - 0.8, -3.5), -1.6)  # lane edge, bike lane
            heading, turn = 0.0, math.radians(rng.uniform(70, 100))
            gap = rng.uniform(12.0, 25.0)  # car front behind the turn point when it starts
        else:  # oncoming, turning (its left) across the car's lane
            d0 = rng.uniform(road.lane_width * 0.7, road.lane_width * 1.2)
            heading, turn = math.pi, math.radians(rng.uniform(70, 100))
            gap = rng.uniform(25.0, 38.0)
        t_meet = rng.uniform(*COLLISION_WINDOW) * duration
        lead = rng.uniform(TURN_LEAD_MIN, TURN_LEAD_MIN + 1.0)
        straight = 40.0
        s_turn = v_e * (t_meet - lead) + ego.x_front + gap
        s_start = s_turn - straight * math.cos(heading)
        path = _turn_path((s_start, d0), heading, straight, radius, turn, 20.0, road)
        u_hint = straight - bike.wheelbase / 2 - speed * (t_meet - lead)
        u0 = _fit_turn_collision(rng, path, bike, speed, u_hint, straight, lead, ego_motion,
                                 ego, duration)
        if u0 is None:
            return None
        return CyclistMotion(path, SpeedProfile(u0=u0, speed=speed), bike.wheelbase), bike
    if role == 'kerb_stop':
        # A deliberate stop at the kerb: the cyclist approaches the road already braking
        # smoothly (0.8-2 m/s^2 over the last 2-4 s; the braking begins up to 0.5 s before the
        # first frame, or 4 s before the stop in long sequences), the front wheel stopping
        # 0.5-1.0 m before the kerb edge. Not a full-speed ride at the road with a late brake.
        from_right = rng.random() < 0.75
        kerb = road.right_kerb if from_right else road.left_kerb
        toward = 1.0 if from_right else -1.0  # direction of d toward the road
        cross = math.radians(rng.uniform(60.0, 120.0))
        heading = cross if from_right else -cross
        t_stop = rng.uniform(0.4, 0.7) * layout
        brake_time = min(t_stop + float(rng.uniform(0.0, 0.5)), 4.0)
        decel = float(rng.uniform(0.8, 2.0))
        speed = decel * brake_time
        if brake_time < 2.0 or not 1.5 <= speed <= 5.0:
            return None
        s_stop = v_e * t_stop + rng.uniform(8.0, 25.0)
        d_front = kerb - toward * rng.uniform(0.5, 1.0)
        back = 30.0
        start = (s_stop - back * math.cos(heading), d_front - back * math.sin(heading))
        path = _straight_path(rng, start, heading, back + 10.0, road, weave=False)
        stop_at = back - bike.wheelbase / 2
        brake = speed ** 2 / (2 * decel)
        t_brake = t_stop - brake_time
        u0 = stop_at - brake - speed * t_brake
        profile = SpeedProfile(u0=u0, speed=speed, stop_at=stop_at, brake_distance=brake)
        return CyclistMotion(path, profile, bike.wheelbase), bike
    raise ValueError(f'unknown scenario role {role!r}')


def sample_scene(scenario: str, seed: int, frames: int, fps: float, camera: CameraModel,
                 ego_speed: float | None = None, ego_yaw_rate: float | str | None = None,
                 ego: EgoVehicle | None = None, max_tries: int = 200) -> SceneSpec:
    """Draw a scene of the scenario (or 'random') that meets every outcome constraint."""
    if scenario != 'random' and scenario not in SCENARIOS:
        raise ValueError(f'unknown scenario {scenario!r} (known: {", ".join(SCENARIOS)}, random)')
    if frames < 1:
        raise ValueError(f'frames must be >= 1, got {frames}')
    if not fps > 0:
        raise ValueError(f'fps must be > 0, got {fps}')
    rng = np.random.default_rng(seed)
    duration = (frames - 1) / fps
    short = duration < MIN_COLLISION_DURATION
    if scenario == 'random':
        # Clips too short to hold a collision draw among the scenarios that can be that short.
        choices = [s for s in SCENARIOS if not (short and s in COLLISION_SCENARIOS)]
        scenario = str(rng.choice(choices))
    ego = EgoVehicle() if ego is None else ego
    if short and scenario in COLLISION_SCENARIOS:
        raise ValueError(f'scenario {scenario} needs a sequence of at least '
                         f'{MIN_COLLISION_DURATION:g} s so the collision can happen inside it; '
                         f'{frames} frames at {fps:g} fps last {duration:.2f} s')
    times = np.arange(frames) / fps
    for _ in range(max_tries):
        ego_motion = sample_ego(rng, scenario, ego_speed, ego_yaw_rate)
        road = sample_road(rng, ego_motion.curvature)
        roles = [scenario] if scenario != 'multi' else _multi_roles(rng, short)
        cyclists: list[CyclistSpec] = []
        for k, role in enumerate(roles):
            spec = _try_cyclist(rng, role, road, ego_motion, ego, duration, times, camera,
                                cyclists, tries=40 if k else 60)
            if spec is None:
                break
            spec.trackid = f'cyclist_{(seed % 9000 + 1000) * 100 + k:06d}'
            cyclists.append(spec)
        else:
            return SceneSpec(scenario=scenario, seed=seed, fps=fps, frames=frames,
                             ego_motion=ego_motion, ego_vehicle=ego, road=road, cyclists=cyclists)
    raise ScenarioError(f'could not draw a {scenario} scene for {frames} frames at {fps} fps '
                        f'(seed {seed}); try a longer sequence')


def _multi_roles(rng: np.random.Generator, short: bool) -> list[str]:
    n = int(rng.integers(2, 5))
    pool = [s for s in SINGLE_SCENARIOS if not (short and s in COLLISION_SCENARIOS)]
    return [str(r) for r in rng.choice(pool, size=n)]


def _try_cyclist(rng, role, road, ego_motion, ego, duration, times, camera, others,
                 tries: int) -> CyclistSpec | None:
    for _ in range(tries):
        drawn = _draw_cyclist(rng, role, road, ego_motion, ego, duration)
        if drawn is None:
            continue
        motion, bike = drawn
        collides = role in COLLISION_SCENARIOS
        if collides:
            t_c = first_entry_time(motion, ego_motion, ego, duration)
            lo, hi = COLLISION_WINDOW
            if t_c is None or not (lo * duration - 1e-6 <= t_c <= hi * duration + 1e-6):
                continue
            if not _solid_hit(motion, ego_motion, ego, t_c):
                continue
            before = times[times < t_c]
        else:
            t_c = None
            if min_footprint_distance(motion, ego_motion, ego, duration + CLEAR_HORIZON) \
                    < CLEAR_MARGIN:
                continue
            before = times
        # In view for half the frames before the outcome, or 3 s of them in long sequences.
        fps = 1.0 / (times[1] - times[0]) if len(times) > 1 else 1.0
        need = min(0.5, 3.0 * fps / max(len(before), 1))
        if _visible_fraction_of_frames(motion, before, ego_motion, camera) < need:
            continue
        if not _apart_from(motion, others, times):
            continue
        return CyclistSpec(trackid='', role=role, motion=motion, bike=bike,
                           expect_collision=collides, collision_time=t_c)
    return None


def _solid_hit(motion: CyclistMotion, ego_motion: EgoMotion, ego: EgoVehicle,
               t_c: float) -> bool:
    """The contact is a real hit, not a graze: it starts in the car's front 2 m (its front or
    the front of a side) and the cyclist is still in the footprint 0.1 s later."""
    p, q = cyclist_segment_in_base(motion, ego_motion, np.array([t_c + 1e-4, t_c + 0.1]))
    front_zone = segment_hits_box(p[:1], q[:1], ego.x_front - 2.0, ego.x_front,
                                  -ego.width / 2, ego.width / 2)[0]
    return bool(front_zone and _segment_hits_rect(p[1:], q[1:], ego)[0])


def _apart_from(motion: CyclistMotion, others: list[CyclistSpec], times: np.ndarray,
                min_gap: float = 1.2) -> bool:
    """True when this cyclist never comes within min_gap of another (they would overlap)."""
    if not others:
        return True
    t = np.linspace(times[0], times[-1], max(len(times) * 4, 2))
    rear, front = motion.contacts(t)
    for other in others:
        orear, ofront = other.motion.contacts(t)
        for a in (rear, front, 0.5 * (rear + front)):
            for b in (orear, ofront, 0.5 * (orear + ofront)):
                if np.min(np.hypot(*(a - b).T)) < min_gap:
                    return False
    return True


__all__ = ['SCENARIOS', 'SINGLE_SCENARIOS', 'COLLISION_SCENARIOS', 'COLLISION_WINDOW',
           'CLEAR_MARGIN', 'CLEAR_HORIZON', 'RoadLayout', 'BicycleSpec', 'CyclistSpec',
           'SceneSpec', 'ScenarioError', 'sample_scene', 'sample_bicycle',
           'cyclist_segment_in_base', 'segment_rect_distance']
