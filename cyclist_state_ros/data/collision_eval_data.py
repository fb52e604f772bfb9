"""Sequences for `cyclist-state evaluate collision`: synthetic scenes or bags -> EvalSequence.

Synthetic: scenes come from the renderer's scenario module (sample_scene: the same draws
`cyclist-state synth` renders). By default their ground truth (SequenceTruth, the shared format) is
computed here from the scene geometry without rendering images: each wheel is the tyre's outer
circle from the renderer's own geometry (render.cyclist_wheel_circles: lean and steering
included), projected exactly as the renderer's outline of the tyre (CameraModel.project_tyre: a
torus of the tread's width); its visible fraction counts only the image border. With
render_truth the renderer's own per-frame truth is used, which also counts occlusion by riders
and other cyclists (slower: every frame is rendered).
Bags: /ground_truth/ellipses (with the wheel labels), /ground_truth/states,
/ground_truth/collisions, /vehicle/odometry and /camera/camera_info; or the wheel detector + ellipse fitter on
/camera/image_raw for --source pipeline.
Ground-truth ellipses are fed with Gaussian noise on every parameter (angle noise scaled by the
semi-major axis) so the evaluation is not of a noiseless oracle.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np

from cyclist_state_ros.core.camera import CameraModel, camera_to_tdcb_json, tdcb_default_camera
from cyclist_state_ros.core.collision_metrics import EvalFrame, EvalSequence, TrueCyclist
from cyclist_state_ros.core.ego import EgoVehicle
from cyclist_state_ros.core.ellipse import ellipse_points
from cyclist_state_ros.core.tracking import FrameInput
from cyclist_state_ros.core.types import Ellipse, WHEEL_FRONT, WHEEL_REAR
from cyclist_state_ros.core.wheel_geometry import wrap_angle
from cyclist_state_ros.data.groundtruth import (CollisionTruth, CyclistTruth, EgoTruth, FrameTruth,
                                                SequenceTruth, WheelTruth)


class SequenceUnusable(ValueError):
    """A sequence the evaluation cannot use (no ground truth, no scene for the seed); named."""


def noisy_ellipse(e: Ellipse, sigma_px: float, rng: np.random.Generator) -> Ellipse:
    if sigma_px <= 0:
        return e
    n = rng.normal(0.0, sigma_px, 5)
    return Ellipse(e.center_x + n[0], e.center_y + n[1], max(e.semi_major + n[2], 0.5),
                   max(e.semi_minor + n[3], 0.5), e.angle + n[4] / max(e.semi_major, 1.0))


def _visible_fraction(e: Ellipse, camera: CameraModel, n: int = 64) -> float:
    pts = ellipse_points(e, n)
    inside = ((pts[:, 0] >= 0) & (pts[:, 0] <= camera.width - 1) & (pts[:, 1] >= 0)
              & (pts[:, 1] <= camera.height - 1))
    return float(inside.mean())


def scene_truth(scene, camera: CameraModel) -> SequenceTruth:
    """SequenceTruth of a renderer SceneSpec, computed from its geometry (no images)."""
    from cyclist_state_ros.data.synth.geometry import world_to_base
    from cyclist_state_ros.data.synth.render import cyclist_wheel_circles

    times = scene.times
    ex, ey, eyaw = scene.ego_motion.pose(times)
    frames = [FrameTruth(frame=k, time=float(t),
                         ego=EgoTruth(x=float(ex[k]), y=float(ey[k]), yaw=float(eyaw[k]),
                                      speed=scene.ego_motion.speed,
                                      yaw_rate=scene.ego_motion.yaw_rate))
              for k, t in enumerate(times)]
    collisions = []
    for index, spec in enumerate(scene.cyclists):
        st = spec.motion.state(times)
        mid_b = world_to_base(np.stack([st['x'], st['y']], -1), ex, ey, eyaw)
        vel = np.stack([st['vx'], st['vy']], -1)
        c, s = np.cos(eyaw), np.sin(eyaw)
        vel_b = np.stack([c * vel[:, 0] + s * vel[:, 1], -s * vel[:, 0] + c * vel[:, 1]], -1)
        heading_b = st['heading'] - eyaw
        for k in range(len(times)):
            frames[k].cyclists.append(CyclistTruth(
                trackid=spec.trackid, x=float(mid_b[k, 0]), y=float(mid_b[k, 1]),
                vx=float(vel_b[k, 0]), vy=float(vel_b[k, 1]),
                heading=float(wrap_angle(heading_b[k])),
                speed=float(st['speed'][k]), wheel_diameter=spec.bike.wheel_diameter,
                wheelbase=spec.bike.wheelbase))
            # The renderer's exact wheels (lean into curves, steering): the same circles it
            # projects for its own truth.
            circles = cyclist_wheel_circles(scene, index, float(times[k]))
            for label, circle in zip((WHEEL_REAR, WHEEL_FRONT), circles):
                e = camera.project_tyre(circle.center, circle.normal, circle.radius,
                                        circle.tread_width)
                if e is None:
                    continue
                vis = _visible_fraction(e, camera)
                if vis <= 0.0:
                    continue
                frames[k].wheels.append(WheelTruth(trackid=spec.trackid, wheel=label, ellipse=e,
                                                   visible_fraction=vis))
        t_col = spec.collision_time
        collisions.append(CollisionTruth(
            trackid=spec.trackid, collides=t_col is not None, time=t_col,
            frame=None if t_col is None else int(math.ceil(t_col * scene.fps - 1e-9))))
    ego = scene.ego_vehicle
    return SequenceTruth(sequence=f'{scene.scenario}_{scene.seed}', scenario=scene.scenario,
                         seed=scene.seed, fps=scene.fps, image_width=camera.width,
                         image_height=camera.height, camera=camera_to_tdcb_json(camera),
                         ego_vehicle={'length': ego.length, 'width': ego.width,
                                      'rear_overhang': ego.rear_overhang},
                         collisions=collisions, frames=frames)


def rendered_scene_truth(scene, camera: CameraModel, seed: int) -> SequenceTruth:
    """SequenceTruth from the renderer itself (occlusion-aware visible fractions; renders every
    frame, so about 0.1 s a frame at 1024x512)."""
    from dataclasses import asdict

    from cyclist_state_ros.data.synth.render import SequenceRenderer
    from cyclist_state_ros.data.synth.writer import collision_truth, sequence_id

    renderer = SequenceRenderer(scene, camera, seed, None)
    frames = [renderer.render(i).truth for i in range(scene.frames)]
    return SequenceTruth(sequence=sequence_id(scene), scenario=scene.scenario, seed=scene.seed,
                         fps=scene.fps, image_width=camera.width, image_height=camera.height,
                         camera=camera_to_tdcb_json(camera),
                         ego_vehicle=asdict(scene.ego_vehicle),
                         collisions=collision_truth(scene), frames=frames)


def truth_to_sequence(truth: SequenceTruth, camera: CameraModel, noise_px: float,
                      min_visible: float, rng: np.random.Generator) -> EvalSequence:
    """The predictor's view of a SequenceTruth: noisy ellipses of the visible-enough wheels."""
    frames = []
    for f in truth.frames:
        wheels = [w for w in f.wheels if w.visible_fraction >= min_visible]
        ellipses = [noisy_ellipse(w.ellipse, noise_px, rng) for w in wheels]
        frames.append(EvalFrame(
            time=f.time, frame=FrameInput(ellipses, np.array([w.wheel for w in wheels], int)),
            ego_speed=f.ego.speed, ego_yaw_rate=f.ego.yaw_rate, ego_pose=(f.ego.x, f.ego.y,
                                                                          f.ego.yaw),
            cyclists=[TrueCyclist(c.trackid, c.x, c.y, c.heading, c.speed) for c in f.cyclists]))
    ego = EgoVehicle(**truth.ego_vehicle)
    return EvalSequence(name=truth.sequence, scenario=truth.scenario, camera=camera, ego=ego,
                        frames=frames,
                        collision_times={c.trackid: (c.time if c.collides else None)
                                         for c in truth.collisions})


def noise_rng(seed: int) -> np.random.Generator:
    """The noise stream `evaluate collision --seed SEED` hands synthetic_jobs (each scene draws
    its own noise seed from it, in plan order) or bag_jobs."""
    return np.random.default_rng(seed + 7919)


@dataclass(frozen=True)
class SequenceJob:
    """A named sequence, built when called."""

    name: str  # the plan entry: scenario asked for and seed, e.g. turn_across_134
    build: Callable[[], EvalSequence]

    def __call__(self) -> EvalSequence:
        return self.build()


def synthetic_jobs(n: int, seed: int, scenario: str, frames: int, fps: float, width: int,
                   height: int, noise_px: float, min_visible: float,
                   rng: np.random.Generator, render_truth: bool = False) -> list[SequenceJob]:
    """Lazy sequence builders (so the progress bar moves with the work). render_truth: take the
    ground truth from the renderer (occlusion by riders and other cyclists counted)."""
    from cyclist_state_ros.data.synth.scenarios import SCENARIOS, ScenarioError, sample_scene

    camera = tdcb_default_camera(width, height)
    if scenario == 'canonical':
        plan = [(name, seed + i) for name in SCENARIOS for i in range(n)]
    elif scenario == 'random' or scenario in SCENARIOS:
        plan = [(scenario, seed + i) for i in range(n)]
    else:
        raise ValueError(f'unknown --scenario {scenario!r} (known: {", ".join(SCENARIOS)}, '
                         'random, canonical)')
    # One noise stream per sequence, so a sequence's input does not depend on the others.
    seeds = rng.integers(0, 2 ** 31, size=len(plan))

    def job(name: str, s: int, noise_seed: int) -> SequenceJob:
        def build() -> EvalSequence:
            try:
                scene = sample_scene(name, s, frames, fps, camera)
            except ScenarioError as exc:
                raise SequenceUnusable(f'{name} seed {s}: {exc}') from None
            truth = (rendered_scene_truth(scene, camera, s) if render_truth
                     else scene_truth(scene, camera))
            seq = truth_to_sequence(truth, camera, noise_px, min_visible,
                                    np.random.default_rng(noise_seed))
            seq.roles = {c.trackid: c.role for c in scene.cyclists}
            return seq
        return SequenceJob(f'{name}_{s}', build)

    return [job(name, s, int(ns)) for (name, s), ns in zip(plan, seeds)]


def _bag_folders(root: Path) -> list[Path]:
    root = Path(root)
    if not root.exists():
        raise FileNotFoundError(f'{root}: bag folder not found')
    if (root / 'metadata.yaml').is_file() or root.suffix == '.mcap':
        return [root]
    bags = sorted(p for p in root.iterdir()
                  if (p / 'metadata.yaml').is_file() or p.suffix == '.mcap'
                  or (p.is_dir() and any(p.glob('*.mcap'))))
    if not bags:
        raise FileNotFoundError(f'{root}: no rosbag2 folders or .mcap files in it')
    return bags


def bag_jobs(root: Path, source: str, noise_px: float, min_visible: float,
             rng: np.random.Generator, weights: Path | None = None
             ) -> list[Callable[[], EvalSequence]]:
    bags = _bag_folders(root)
    seeds = rng.integers(0, 2 ** 31, size=len(bags))
    pipeline: list = []  # built once, on the first bag that needs it

    def job(bag: Path, seed: int) -> Callable[[], EvalSequence]:
        def build() -> EvalSequence:
            if source == 'pipeline' and not pipeline:
                pipeline.append(_Pipeline(weights))
            return bag_sequence(bag, source, noise_px, min_visible, np.random.default_rng(seed),
                                pipeline[0] if pipeline else None)
        return build

    return [job(b, int(s)) for b, s in zip(bags, seeds)]


def bag_sequence(bag: Path, source: str, noise_px: float, min_visible: float,
                 rng: np.random.Generator, pipeline: '_Pipeline | None' = None) -> EvalSequence:
    """One bag -> EvalSequence; ground truth from its /ground_truth/* topics."""
    from cyclist_state_ros import conversions
    from cyclist_state_ros.data.bag import BagReader
    from cyclist_state_ros.data.tdcb_bag import (CAMERA_INFO_TOPIC, GT_COLLISIONS_TOPIC,
                                                 GT_ELLIPSES_TOPIC, GT_STATES_TOPIC, IMAGE_TOPIC,
                                                 ODOMETRY_TOPIC)

    reader = BagReader(bag)
    topics = [CAMERA_INFO_TOPIC, ODOMETRY_TOPIC, GT_STATES_TOPIC, GT_COLLISIONS_TOPIC,
              GT_ELLIPSES_TOPIC if source == 'gt' else IMAGE_TOPIC]
    counts = reader.count()
    for t in (GT_STATES_TOPIC, GT_COLLISIONS_TOPIC, topics[-1]):
        if not counts.get(t):
            raise SequenceUnusable(f'{bag}: no {t} messages (needed for the evaluation)')
    mount = tdcb_default_camera()
    by_stamp: dict[int, dict] = {}
    for m in reader.messages(topics):
        msg = m.decode()
        stamp = conversions.stamp_to_ns(msg.header.stamp)
        by_stamp.setdefault(stamp, {})[m.topic] = msg
    if source == 'pipeline' and pipeline is None:
        pipeline = _Pipeline()
    stamps = sorted(s for s, d in by_stamp.items() if GT_STATES_TOPIC in d)
    if not stamps:
        raise SequenceUnusable(f'{bag}: no frames with ground-truth states')
    t0 = stamps[0]
    camera = None
    frames = []
    collision_times: dict[str, float | None] = {}
    for stamp in stamps:
        d = by_stamp[stamp]
        t = (stamp - t0) * 1e-9
        if CAMERA_INFO_TOPIC in d:
            camera = conversions.camera_info_to_camera(
                d[CAMERA_INFO_TOPIC], x=mount.x, y=mount.y, z=mount.z, yaw=mount.yaw,
                pitch=mount.pitch, roll=mount.roll)
        if camera is None:
            continue
        speed, yaw_rate, pose = 0.0, 0.0, (0.0, 0.0, 0.0)
        if ODOMETRY_TOPIC in d:
            odo = d[ODOMETRY_TOPIC]
            speed, yaw_rate = conversions.odometry_to_ego_motion(odo)
            q = odo.pose.pose.orientation
            pose = (odo.pose.pose.position.x, odo.pose.pose.position.y,
                    2.0 * math.atan2(q.z, q.w))
        if source == 'gt':
            wheels = [w for w in conversions.msg_to_ellipses(d[GT_ELLIPSES_TOPIC])
                      if w.support >= min_visible]  # support carries the visible fraction
            # As the synthetic truth feed: no groups, the predictor pairs the wheels itself.
            frame = FrameInput([noisy_ellipse(w.ellipse, noise_px, rng) for w in wheels],
                               np.array([w.wheel for w in wheels], int))
        else:
            if IMAGE_TOPIC not in d:
                continue
            frame = pipeline(d[IMAGE_TOPIC])
        truth = conversions.msg_to_states(d[GT_STATES_TOPIC])
        for w in conversions.msg_to_warnings(d[GT_COLLISIONS_TOPIC]):
            if math.isfinite(w.time_to_collision) and w.level > 0:
                collision_times.setdefault(w.cyclist_id, t + w.time_to_collision)
            else:
                collision_times.setdefault(w.cyclist_id, None)
        frames.append(EvalFrame(time=t, frame=frame,
                                ego_speed=speed, ego_yaw_rate=yaw_rate, ego_pose=pose,
                                cyclists=[TrueCyclist(s.id, s.x, s.y, s.heading, s.speed)
                                          for s in truth]))
    if camera is None:
        raise SequenceUnusable(f'{bag}: no {CAMERA_INFO_TOPIC} messages')
    # A cyclist first listed as clear but later colliding: the collision wins.
    return EvalSequence(name=Path(bag).name, scenario=_scenario_of(Path(bag).name),
                        camera=camera, ego=EgoVehicle(), frames=frames,
                        collision_times=collision_times)


def _scenario_of(name: str) -> str:
    from cyclist_state_ros.data.synth.scenarios import SCENARIOS
    return next((s for s in sorted(SCENARIOS, key=len, reverse=True) if s in name), 'bag')


class _Pipeline:
    """Wheel detector + ellipse fitter on one image message (the graph's first two stages)."""

    def __init__(self, weights: Path | None = None) -> None:
        from cyclist_state_ros.core.ellipse_fit import fit_wheel_ellipses
        from cyclist_state_ros.core.wheel_detector import WheelDetector
        self.fit = fit_wheel_ellipses
        self.detector = WheelDetector(weights)  # None: the model shipped in the package

    def __call__(self, image_msg) -> FrameInput:
        from cyclist_state_ros.nodes.common import image_msg_to_array
        image = image_msg_to_array(image_msg)
        encoding = 'mono8' if image.ndim == 2 else 'bgr8'
        detections = self.detector.detect(image, encoding)
        # As the graph: labels and groups are the detections' (the fitter copies them).
        return FrameInput.from_wheels(self.fit(image, detections, encoding=encoding))
