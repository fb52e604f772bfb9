"""Tsinghua-Daimler Cyclist Benchmark (TDCB) layout: paths, labelData and camera JSON, images.

Layout (exactly as distributed, see ../shared/notes/tdcb-format.md):
  {root}/{type}/{split}/tsinghuaDaimlerDataset/tsinghuaDaimlerDataset_{seq}_{frame:0>9}_{type}{ext}
with type one of leftImg8bit (.png), labelData (.json), disparity (.png), camera (.json),
detections (.json). `seq` may itself contain underscores (real ids look like 2014-12-04_082614);
the frame counter is always the 9 digits before the type.

API:
  tdcb_path(root, type, split, seq, frame) -> Path;  parse_tdcb_name(name) -> TdcbName
  list_sequences(root, split) -> [seq];  list_frames(root, split, seq) -> [frame] (sorted)
  read_label_file(path) / write_label_file(path, LabelFile);  LabelFile.from_dict / to_dict
  read_camera(path, width, height) -> CameraModel;  write_camera(path, camera)
  read_image(path) -> (H, W, 3) uint8 BGR;  write_image(path, image)
Every error names the file and, for JSON, the bad field. Writers are atomic (temp file + rename),
so an interrupted writer never leaves half a file.
"""
from __future__ import annotations

from dataclasses import dataclass, field
import json
import os
from pathlib import Path
import re
from typing import Any

import numpy as np

from cyclist_state_ros.core.camera import (CameraModel, camera_from_tdcb_json,
                                           camera_to_tdcb_json)

DATASET = 'tsinghuaDaimlerDataset'
TYPE_EXTENSIONS = {'leftImg8bit': '.png', 'labelData': '.json', 'disparity': '.png',
                   'camera': '.json', 'detections': '.json'}
SPLITS = ('train', 'valid', 'test', 'NonVRU')
IDENTITIES = ('unlabeled', 'pedestrian', 'cyclist', 'motorcyclist', 'tricyclist',
              'wheelchairuser', 'mopedrider')
BOX_TAGS = ('out_of_image', 'unsure_box', 'occluded>10', 'occluded>40', 'occluded>80')

_NAME_RE = re.compile(rf'^{DATASET}_(?P<seq>.+)_(?P<frame>\d{{9}})_(?P<type>[A-Za-z0-9]+)'
                      r'(?P<ext>\.[A-Za-z0-9]+)$')


@dataclass(frozen=True)
class TdcbName:
    """The parts of a TDCB file name."""

    sequence: str
    frame: int
    type: str
    ext: str


def tdcb_filename(type_: str, sequence: str, frame: int, ext: str | None = None) -> str:
    if type_ not in TYPE_EXTENSIONS and ext is None:
        raise ValueError(f'unknown TDCB file type {type_!r} (known: {", ".join(TYPE_EXTENSIONS)})')
    if not 0 <= int(frame) < 10 ** 9:
        raise ValueError(f'TDCB frame counter must have at most 9 digits, got {frame}')
    if not sequence or '/' in sequence:
        raise ValueError(f'invalid TDCB sequence id {sequence!r}')
    ext = TYPE_EXTENSIONS[type_] if ext is None else ext
    return f'{DATASET}_{sequence}_{int(frame):0>9}_{type_}{ext}'


def tdcb_dir(root: Path, type_: str, split: str) -> Path:
    return Path(root) / type_ / split / DATASET


def tdcb_path(root: Path, type_: str, split: str, sequence: str, frame: int,
              ext: str | None = None) -> Path:
    """The path of one TDCB file (layout in the module docstring)."""
    return tdcb_dir(root, type_, split) / tdcb_filename(type_, sequence, frame, ext)


def parse_tdcb_name(name: str | Path) -> TdcbName:
    """Split a TDCB file name (or path) into sequence, frame, type and extension."""
    base = Path(name).name
    m = _NAME_RE.match(base)
    if m is None:
        raise ValueError(f'{name}: not a TDCB file name '
                         f'({DATASET}_<seq>_<9-digit frame>_<type><ext>)')
    return TdcbName(m['seq'], int(m['frame']), m['type'], m['ext'])


def _names_in(root: Path, split: str, type_: str) -> list[TdcbName]:
    folder = tdcb_dir(root, type_, split)
    if not folder.is_dir():
        raise FileNotFoundError(f'{folder}: no TDCB {type_} folder for split {split!r}')
    names = []
    for path in folder.iterdir():
        try:
            parsed = parse_tdcb_name(path.name)
        except ValueError:
            continue  # temp files and foreign files are not frames
        if parsed.type == type_:
            names.append(parsed)
    return names


def list_sequences(root: Path, split: str, type_: str = 'leftImg8bit') -> list[str]:
    """Sorted sequence ids that have at least one file of type_ in the split."""
    return sorted({n.sequence for n in _names_in(root, split, type_)})


def list_frames(root: Path, split: str, sequence: str, type_: str = 'leftImg8bit') -> list[int]:
    """Frame counters of one sequence, ascending."""
    frames = sorted(n.frame for n in _names_in(root, split, type_) if n.sequence == sequence)
    if not frames:
        raise FileNotFoundError(f'{tdcb_dir(root, type_, split)}: no {type_} frames of '
                                f'sequence {sequence!r}')
    return frames


# ---------------------------------------------------------------- labelData

_BOX_FIELDS = ('mincol', 'minrow', 'maxcol', 'maxrow', 'identity', 'tags', 'uniqueid', 'trackid',
               'type', 'children')
_FILE_FIELDS = ('imagename', 'children', 'identity', 'tags')


@dataclass
class LabelBox:
    """One labelled object: integer pixel box (upper-left, bottom-right) and its identity."""

    mincol: int
    minrow: int
    maxcol: int
    maxrow: int
    identity: str
    trackid: str
    uniqueid: int
    tags: list[str] = field(default_factory=list)
    type: str = 'rect'
    children: list = field(default_factory=list)
    score: float | None = None  # detection files only
    extra: dict[str, Any] = field(default_factory=dict)  # unknown fields, kept on round trip

    @property
    def width(self) -> int:
        return self.maxcol - self.mincol

    @property
    def height(self) -> int:
        return self.maxrow - self.minrow

    @classmethod
    def from_dict(cls, data: dict, source: str = 'labelData') -> 'LabelBox':
        if not isinstance(data, dict):
            raise ValueError(f'{source}: expected an object, got {type(data).__name__}')
        for key in ('mincol', 'minrow', 'maxcol', 'maxrow', 'identity'):
            if key not in data:
                raise ValueError(f'{source}: missing field {key!r}')
        coords = {}
        for key in ('mincol', 'minrow', 'maxcol', 'maxrow'):
            value = data[key]
            if isinstance(value, bool) or not isinstance(value, (int, float)) \
                    or value != int(value):
                raise ValueError(f'{source}: field {key!r} must be an integer, got {value!r}')
            coords[key] = int(value)
        if coords['maxcol'] < coords['mincol'] or coords['maxrow'] < coords['minrow']:
            raise ValueError(f'{source}: box has max < min ({coords})')
        identity = data['identity']
        if identity not in IDENTITIES:
            raise ValueError(f'{source}: field \'identity\' must be one of {IDENTITIES}, '
                             f'got {identity!r}')
        tags = data.get('tags', [])
        if not isinstance(tags, list) or not all(isinstance(t, str) for t in tags):
            raise ValueError(f'{source}: field \'tags\' must be a list of strings, got {tags!r}')
        uniqueid = data.get('uniqueid', -1)
        if isinstance(uniqueid, bool) or not isinstance(uniqueid, int):
            raise ValueError(f'{source}: field \'uniqueid\' must be an integer, got {uniqueid!r}')
        trackid = data.get('trackid', '')
        if not isinstance(trackid, str):
            raise ValueError(f'{source}: field \'trackid\' must be a string, got {trackid!r}')
        children = data.get('children', [])
        if not isinstance(children, list):
            raise ValueError(f'{source}: field \'children\' must be a list, got {children!r}')
        score = data.get('score')
        if score is not None and (isinstance(score, bool) or not isinstance(score, (int, float))):
            raise ValueError(f'{source}: field \'score\' must be a number, got {score!r}')
        extra = {k: v for k, v in data.items() if k not in _BOX_FIELDS and k != 'score'}
        return cls(identity=identity, trackid=trackid, uniqueid=uniqueid, tags=list(tags),
                   type=str(data.get('type', 'rect')), children=children,
                   score=None if score is None else float(score), extra=extra, **coords)

    def to_dict(self) -> dict:
        out: dict[str, Any] = {'mincol': int(self.mincol), 'minrow': int(self.minrow),
                               'maxcol': int(self.maxcol), 'maxrow': int(self.maxrow),
                               'identity': self.identity, 'tags': list(self.tags),
                               'uniqueid': int(self.uniqueid), 'trackid': self.trackid,
                               'type': self.type, 'children': list(self.children)}
        if self.score is not None:
            out['score'] = float(self.score)
        out.update(self.extra)
        return out


@dataclass
class LabelFile:
    """One labelData (or detections) JSON file: the image it belongs to and its boxes."""

    imagename: str
    children: list[LabelBox] = field(default_factory=list)
    identity: str = 'entitylist'
    tags: list = field(default_factory=list)
    # Unknown top-level fields such as @converter, @date, @version, @source, kept on round trip.
    extra: dict[str, Any] = field(default_factory=dict)

    @classmethod
    def from_dict(cls, data: dict, source: str = 'labelData') -> 'LabelFile':
        if not isinstance(data, dict):
            raise ValueError(f'{source}: top level must be an object, got {type(data).__name__}')
        if 'imagename' not in data or not isinstance(data['imagename'], str):
            raise ValueError(f'{source}: missing or non-string field \'imagename\'')
        children = data.get('children', [])
        if not isinstance(children, list):
            raise ValueError(f'{source}: field \'children\' must be a list')
        tags = data.get('tags', [])
        if not isinstance(tags, list):
            raise ValueError(f'{source}: field \'tags\' must be a list, got {tags!r}')
        boxes = [LabelBox.from_dict(child, f'{source}: children[{i}]')
                 for i, child in enumerate(children)]
        extra = {k: v for k, v in data.items() if k not in _FILE_FIELDS}
        return cls(imagename=data['imagename'], children=boxes,
                   identity=str(data.get('identity', 'entitylist')), tags=tags, extra=extra)

    def to_dict(self) -> dict:
        out: dict[str, Any] = {'imagename': self.imagename,
                               'children': [b.to_dict() for b in self.children],
                               'identity': self.identity, 'tags': list(self.tags)}
        out.update(self.extra)
        return out


def _read_json(path: Path, what: str) -> Any:
    path = Path(path)
    try:
        return json.loads(path.read_text())
    except FileNotFoundError:
        raise FileNotFoundError(f'{path}: {what} file not found') from None
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise ValueError(f'{path}: not valid JSON ({exc})') from None


def write_json_atomic(path: Path, data: Any, indent: int | None = 2) -> None:
    """Write JSON via a temp file in the same folder and rename it into place."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + f'.tmp{os.getpid()}')
    tmp.write_text(json.dumps(data, indent=indent))
    tmp.replace(path)


def read_label_file(path: Path) -> LabelFile:
    return LabelFile.from_dict(_read_json(path, 'labelData'), str(path))


def write_label_file(path: Path, label: LabelFile) -> None:
    write_json_atomic(path, label.to_dict())


# ---------------------------------------------------------------- camera

def read_camera(path: Path, width: int = 2048, height: int = 1024) -> CameraModel:
    """CameraModel of a TDCB camera JSON (width/height: the image size it belongs to)."""
    return camera_from_tdcb_json(_read_json(path, 'camera'), width, height, source=str(path))


def write_camera(path: Path, camera: CameraModel) -> None:
    write_json_atomic(path, camera_to_tdcb_json(camera))


# ---------------------------------------------------------------- images

# What read_image (cv2.imread) reads; used wherever a folder of images is listed.
IMAGE_SUFFIXES = ('.png', '.jpg', '.jpeg', '.bmp', '.tif', '.tiff', '.ppm', '.pgm')


def list_images(folder: Path, what: str = 'image') -> list[Path]:
    """Sorted image files of a folder; errors name the folder and what it was for."""
    folder = Path(folder)
    if not folder.is_dir():
        raise FileNotFoundError(f'{folder}: {what} folder not found')
    files = sorted(p for p in folder.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES)
    if not files:
        raise ValueError(f'{folder}: no images in the {what} folder ({", ".join(IMAGE_SUFFIXES)})')
    return files


def read_image(path: Path) -> np.ndarray:
    """(H, W, 3) uint8 BGR image of a leftImg8bit PNG (or any image cv2 reads)."""
    import cv2
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f'{path}: image file not found')
    image = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if image is None:
        raise ValueError(f'{path}: not a readable image')
    return image


def write_image(path: Path, image: np.ndarray, png_compression: int = 1) -> None:
    """Write an image atomically (the extension picks the format)."""
    import cv2
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    ok, buf = cv2.imencode(path.suffix, image, [cv2.IMWRITE_PNG_COMPRESSION, png_compression])
    if not ok:
        raise ValueError(f'{path}: could not encode image of shape {image.shape}')
    tmp = path.with_name(path.name + f'.tmp{os.getpid()}')
    tmp.write_bytes(buf.tobytes())
    tmp.replace(path)
