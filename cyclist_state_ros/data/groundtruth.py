"""Ground truth the TDCB layout lacks: exact wheel ellipses, cyclist 3D states, ego motion, collisions.

One JSON file per sequence, beside TDCB's own folders:
  {root}/groundtruth/{split}/tsinghuaDaimlerDataset/tsinghuaDaimlerDataset_{seq}_groundtruth.json
Everything in base_link of the frame it belongs to (ego motion already applied), SI units, pixels for
image quantities; ellipse angles as in cyclist_state_ros.core.types.Ellipse.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass, field
import json
import math
from pathlib import Path

from cyclist_state_ros.core.types import Ellipse, WHEEL_FRONT, WHEEL_REAR

WHEEL_NAMES = {WHEEL_FRONT: 'front', WHEEL_REAR: 'rear'}
WHEEL_CODES = {name: code for code, name in WHEEL_NAMES.items()}


@dataclass
class WheelTruth:
    trackid: str
    wheel: int  # WHEEL_FRONT or WHEEL_REAR
    ellipse: Ellipse
    visible_fraction: float  # of the tyre's outer contour, after occlusion and image borders


@dataclass
class CyclistTruth:
    trackid: str
    x: float  # m, midpoint between the two wheel contact points
    y: float
    vx: float  # m/s over ground, in base_link axes
    vy: float
    heading: float  # rad, direction of travel from base_link +x toward +y
    speed: float
    wheel_diameter: float  # m, tyre outer diameter
    wheelbase: float  # m
    lean: float = 0.0  # rad, bicycle roll; + leans to its left (base_link +y when heading +x)


@dataclass
class EgoTruth:
    x: float  # m, pose in the world frame of the sequence (base_link at frame 0)
    y: float
    yaw: float
    speed: float  # m/s, forward
    yaw_rate: float  # rad/s


@dataclass
class FrameTruth:
    frame: int  # TDCB frame counter
    time: float  # s since the sequence's first frame
    ego: EgoTruth
    cyclists: list[CyclistTruth] = field(default_factory=list)
    wheels: list[WheelTruth] = field(default_factory=list)


@dataclass
class CollisionTruth:
    trackid: str
    collides: bool
    time: float | None = None  # s since first frame: first time the cyclist enters the footprint
    frame: int | None = None


@dataclass
class SequenceTruth:
    sequence: str
    scenario: str
    seed: int
    fps: float
    image_width: int
    image_height: int
    camera: dict  # TDCB camera JSON dict
    ego_vehicle: dict  # EgoVehicle fields: length, width, rear_overhang
    collisions: list[CollisionTruth] = field(default_factory=list)
    frames: list[FrameTruth] = field(default_factory=list)

    def collision_for(self, trackid: str) -> CollisionTruth | None:
        return next((c for c in self.collisions if c.trackid == trackid), None)

    @property
    def first_collision_time(self) -> float | None:
        times = [c.time for c in self.collisions if c.collides and c.time is not None]
        return min(times) if times else None


def ground_truth_path(root: Path, split: str, sequence: str) -> Path:
    return (Path(root) / 'groundtruth' / split / 'tsinghuaDaimlerDataset'
            / f'tsinghuaDaimlerDataset_{sequence}_groundtruth.json')


def _finite_or_none(value: float | None) -> float | None:
    return None if value is None or not math.isfinite(value) else value


def write_ground_truth(path: Path, truth: SequenceTruth) -> None:
    data = asdict(truth)
    for frame in data['frames']:
        for wheel in frame['wheels']:
            wheel['wheel'] = WHEEL_NAMES[wheel['wheel']]
    for col in data['collisions']:
        col['time'] = _finite_or_none(col['time'])
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix('.json.tmp')
    tmp.write_text(json.dumps(data, separators=(',', ':')))
    tmp.replace(path)  # atomic: a reader never sees half a file


def read_ground_truth(path: Path) -> SequenceTruth:
    """Parse a ground-truth file; any missing or malformed field raises ValueError naming the file."""
    path = Path(path)
    try:
        data = json.loads(path.read_text())
        frames = []
        for f in data['frames']:
            wheels = [WheelTruth(trackid=w['trackid'], wheel=WHEEL_CODES[w['wheel']],
                                 ellipse=Ellipse(**w['ellipse']),
                                 visible_fraction=float(w['visible_fraction']))
                      for w in f['wheels']]
            frames.append(FrameTruth(frame=int(f['frame']), time=float(f['time']),
                                     ego=EgoTruth(**f['ego']),
                                     cyclists=[CyclistTruth(**c) for c in f['cyclists']],
                                     wheels=wheels))
        return SequenceTruth(
            sequence=str(data['sequence']), scenario=str(data['scenario']), seed=int(data['seed']),
            fps=float(data['fps']), image_width=int(data['image_width']),
            image_height=int(data['image_height']), camera=dict(data['camera']),
            ego_vehicle=dict(data['ego_vehicle']),
            collisions=[CollisionTruth(**c) for c in data['collisions']], frames=frames)
    except FileNotFoundError:
        raise FileNotFoundError(f'{path}: ground-truth file not found') from None
    except (json.JSONDecodeError, KeyError, TypeError, ValueError) as exc:
        raise ValueError(f'{path}: malformed ground-truth file ({type(exc).__name__}: {exc})') from None
