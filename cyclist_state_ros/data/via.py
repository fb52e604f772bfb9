"""VGG Image Annotator (VIA) wheel labels: `via_region_data.json` reader and writer.

File format (VIA 2 region export; VIA 1 dict-of-regions and VIA 2 project files with
`_via_img_metadata` are read too): a dict of entries keyed by `filename + str(size)`:
  {"filename": "a.png", "size": 12345, "file_attributes": {},
   "regions": [{"shape_attributes": {"name": "ellipse", "cx": .., "cy": .., "rx": .., "ry": ..,
                                     "theta": ..},
                "region_attributes": {"wheel": "front"}}]}
Shapes: polygon (all_points_x, all_points_y), rect (x, y, width, height), circle (cx, cy, r),
ellipse (cx, cy, rx, ry, theta in radians; rx along the direction theta from image +x toward +y,
the same convention as core.types.Ellipse.angle). `region_attributes.wheel` is front or rear;
a region without it reads as WHEEL_UNKNOWN, any other value is an error.

API:
  read_via(path) -> dict[filename, list[ViaRegion]]
  ViaRegion(box=(x_min, y_min, x_max, y_max), wheel=WHEEL_FRONT|WHEEL_REAR|WHEEL_UNKNOWN,
            shape='ellipse'|'circle'|'rect'|'polygon', ellipse=Ellipse | None)
    box is derived from any shape (the tight box of the ellipse or circle, the polygon's extent);
    ellipse is set for ellipse and circle regions.
  write_via(path, {filename: ViaImage(size, regions)}, merge=True)
    writes ellipse regions for regions with an ellipse, rect regions otherwise; merge=True keeps
    the entries of an existing file whose filename is not being written (atomic replace).
Filenames are whatever the file says (the synthetic data writes them relative to the split's
leftImg8bit/{split}/tsinghuaDaimlerDataset folder, i.e. bare TDCB image names).
"""
from __future__ import annotations

from dataclasses import dataclass, field
import fcntl
import json
import math
import os
from pathlib import Path

from cyclist_state_ros.core.ellipse import ellipse_bounding_box
from cyclist_state_ros.core.types import Ellipse, WHEEL_FRONT, WHEEL_REAR, WHEEL_UNKNOWN

WHEEL_BY_NAME = {'front': WHEEL_FRONT, 'rear': WHEEL_REAR}
NAME_BY_WHEEL = {code: name for name, code in WHEEL_BY_NAME.items()}
SHAPES = ('polygon', 'rect', 'circle', 'ellipse')


@dataclass
class ViaRegion:
    """One labelled wheel region: its box (px), front/rear, shape name, ellipse if it has one."""

    box: tuple[float, float, float, float]
    wheel: int = WHEEL_UNKNOWN
    shape: str = 'rect'
    ellipse: Ellipse | None = None

    @classmethod
    def from_ellipse(cls, ellipse: Ellipse, wheel: int) -> 'ViaRegion':
        return cls(box=ellipse_bounding_box(ellipse), wheel=wheel, shape='ellipse',
                   ellipse=ellipse)


@dataclass
class ViaImage:
    """Regions of one image and the image file's size in bytes (VIA keys entries by it)."""

    size: int
    regions: list[ViaRegion] = field(default_factory=list)


def _number(shape: dict, key: str, where: str) -> float:
    if key not in shape:
        raise ValueError(f'{where}: shape_attributes lacks {key!r}')
    value = shape[key]
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ValueError(f'{where}: shape_attributes.{key} must be a finite number, got {value!r}')
    return float(value)


def _parse_region(region: dict, where: str) -> ViaRegion:
    if not isinstance(region, dict) or not isinstance(region.get('shape_attributes'), dict):
        raise ValueError(f'{where}: region lacks shape_attributes')
    shape = region['shape_attributes']
    name = shape.get('name')
    ellipse = None
    if name == 'ellipse':
        rx, ry = _number(shape, 'rx', where), _number(shape, 'ry', where)
        if rx <= 0 or ry <= 0:
            raise ValueError(f'{where}: ellipse radii must be positive, got rx={rx} ry={ry}')
        theta = float(shape.get('theta', 0.0))
        ellipse = Ellipse(_number(shape, 'cx', where), _number(shape, 'cy', where), rx, ry, theta)
        box = ellipse_bounding_box(ellipse)
    elif name == 'circle':
        r = _number(shape, 'r', where)
        if r <= 0:
            raise ValueError(f'{where}: circle radius must be positive, got r={r}')
        ellipse = Ellipse(_number(shape, 'cx', where), _number(shape, 'cy', where), r, r, 0.0)
        box = ellipse_bounding_box(ellipse)
    elif name == 'rect':
        x, y = _number(shape, 'x', where), _number(shape, 'y', where)
        w, h = _number(shape, 'width', where), _number(shape, 'height', where)
        if w <= 0 or h <= 0:
            raise ValueError(f'{where}: rect size must be positive, got {w}x{h}')
        box = (x, y, x + w, y + h)
    elif name in ('polygon', 'polyline'):
        xs, ys = shape.get('all_points_x'), shape.get('all_points_y')
        if not isinstance(xs, list) or not isinstance(ys, list) or len(xs) != len(ys) \
                or len(xs) < 2:
            raise ValueError(f'{where}: polygon needs all_points_x and all_points_y of equal '
                             f'length >= 2')
        try:
            xs_f, ys_f = [float(v) for v in xs], [float(v) for v in ys]
        except (TypeError, ValueError):
            raise ValueError(f'{where}: polygon points must be numbers') from None
        box = (min(xs_f), min(ys_f), max(xs_f), max(ys_f))
        name = 'polygon'
    else:
        raise ValueError(f'{where}: unsupported shape {name!r} (known: {", ".join(SHAPES)})')
    attributes = region.get('region_attributes') or {}
    if not isinstance(attributes, dict):
        raise ValueError(f'{where}: region_attributes must be an object')
    label = attributes.get('wheel')
    if isinstance(label, dict):  # VIA checkbox attributes: {"front": true}
        label = next((k for k, v in label.items() if v), None)
    if label in (None, ''):
        wheel = WHEEL_UNKNOWN
    elif isinstance(label, str) and label.strip().lower() in WHEEL_BY_NAME:
        wheel = WHEEL_BY_NAME[label.strip().lower()]
    else:
        raise ValueError(f'{where}: region_attributes.wheel must be front or rear, got {label!r}')
    return ViaRegion(box=tuple(float(v) for v in box), wheel=wheel, shape=name, ellipse=ellipse)


def _load(path: Path) -> dict:
    path = Path(path)
    try:
        data = json.loads(path.read_text())
    except FileNotFoundError:
        raise FileNotFoundError(f'{path}: VIA file not found') from None
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise ValueError(f'{path}: not valid JSON ({exc})') from None
    if isinstance(data, dict) and isinstance(data.get('_via_img_metadata'), dict):
        data = data['_via_img_metadata']  # a VIA 2 project file
    if not isinstance(data, dict):
        raise ValueError(f'{path}: top level must be an object of image entries')
    return data


def read_via(path: Path) -> dict[str, list[ViaRegion]]:
    """Regions per image filename. Raises ValueError naming the file, entry and region."""
    path = Path(path)
    out: dict[str, list[ViaRegion]] = {}
    for key, entry in _load(path).items():
        if not isinstance(entry, dict) or not isinstance(entry.get('filename'), str):
            raise ValueError(f'{path}: entry {key!r} lacks a filename')
        regions = entry.get('regions', [])
        if isinstance(regions, dict):  # VIA 1: {"0": region, ...}
            regions = [regions[k] for k in sorted(regions, key=lambda s: int(s))]
        if not isinstance(regions, list):
            raise ValueError(f'{path}: entry {key!r}: regions must be a list')
        parsed = [_parse_region(r, f'{path}: {entry["filename"]}: region {i}')
                  for i, r in enumerate(regions)]
        out.setdefault(entry['filename'], []).extend(parsed)
    return out


def _region_to_dict(region: ViaRegion) -> dict:
    if region.ellipse is not None:
        e = region.ellipse
        shape = {'name': 'ellipse', 'cx': e.center_x, 'cy': e.center_y, 'rx': e.semi_major,
                 'ry': e.semi_minor, 'theta': e.angle}
    else:
        x0, y0, x1, y1 = region.box
        shape = {'name': 'rect', 'x': x0, 'y': y0, 'width': x1 - x0, 'height': y1 - y0}
    attributes = {'wheel': NAME_BY_WHEEL[region.wheel]} if region.wheel in NAME_BY_WHEEL else {}
    return {'shape_attributes': shape, 'region_attributes': attributes}


def write_via(path: Path, images: dict[str, ViaImage], merge: bool = True) -> None:
    """Write (or merge into) a via_region_data.json; entries of other filenames are kept.

    A lock file beside it serialises concurrent writers (several synth processes on one split).
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path.with_name(path.name + '.lock'), 'w') as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        data: dict = {}
        if merge and path.exists():
            data = {k: v for k, v in _load(path).items()
                    if not (isinstance(v, dict) and v.get('filename') in images)}
        for filename, image in images.items():
            data[f'{filename}{image.size}'] = {
                'filename': filename, 'size': int(image.size), 'file_attributes': {},
                'regions': [_region_to_dict(r) for r in image.regions]}
        tmp = path.with_name(path.name + f'.tmp{os.getpid()}')
        tmp.write_text(json.dumps(data))
        tmp.replace(path)
