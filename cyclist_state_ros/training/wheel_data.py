"""Labelled images for wheel-detector training: readers, in-memory cache, augmentation, crops.

Sources (`--data` arguments):
  synthetic root   {root}/groundtruth/{split}/... per-sequence ground truth (exact wheel ellipses,
                   visibility, cyclist track ids) + {root}/leftImg8bit/{split}/... images
  TDCB-style root  without ground truth: {root}/via/{split}/via_region_data.json + leftImg8bit
  VIA file         a via_region_data.json; images named in it lie beside it (or in --images)
  folder           a folder holding via_region_data.json beside its images
Real VIA labels carry no cyclist grouping, so their wheels train every head except the grouping one.

Crops are taken at a random scale sigma (model-input pixels per pixel of a `reference_width`-wide
frame; the default detector's base pass runs at 1024 / 2048 = 0.5 and its horizon band at 0.75),
so a model trained here sees wheels at every size the two passes hand it.
"""
from __future__ import annotations

from dataclasses import dataclass, field
import math
from pathlib import Path

import cv2
import numpy as np

from cyclist_state_ros.core.ellipse import ellipse_bounding_box
from cyclist_state_ros.core.camera import rescale_pixel_coords
from cyclist_state_ros.core.wheel_detector import resize_for_model
from cyclist_state_ros.data.groundtruth import read_ground_truth
from cyclist_state_ros.training.wheel_targets import CropLabels

GT_SUFFIX = '_groundtruth.json'
GT_PREFIX = 'tsinghuaDaimlerDataset_'
VIA_NAME = 'via_region_data.json'


@dataclass
class LabelledImage:
    """One training image and its wheels (frame pixels)."""

    path: Path
    group: str  # images of one group (a sequence) go to the same side of the train/val split
    boxes: np.ndarray  # (N, 4)
    wheel: np.ndarray  # (N,) WHEEL_*
    group_centers: np.ndarray  # (N, 2), NaN when unknown
    visible: np.ndarray  # (N,) fraction of the tyre contour visible (1 where unknown)
    source: str = ''

    @property
    def n_wheels(self) -> int:
        return len(self.boxes)


def _image_from_wheels(path: Path, group: str, wheels: list, source: str) -> LabelledImage:
    """wheels: [(box, wheel, group_center or None, visible)]."""
    boxes = np.array([w[0] for w in wheels], dtype=float).reshape(-1, 4)
    labels = np.array([w[1] for w in wheels], dtype=int)
    centers = np.array([w[2] if w[2] is not None else (np.nan, np.nan) for w in wheels],
                       dtype=float).reshape(-1, 2)
    visible = np.array([w[3] for w in wheels], dtype=float)
    return LabelledImage(path, group, boxes, labels, centers, visible, source)


def read_synthetic_root(root: Path) -> list[LabelledImage]:
    """Every frame of every ground-truth file under {root}/groundtruth."""
    from cyclist_state_ros.data.tdcb import tdcb_path  # the TDCB layout owner

    root = Path(root)
    files = sorted((root / 'groundtruth').glob(f'*/tsinghuaDaimlerDataset/*{GT_SUFFIX}'))
    images: list[LabelledImage] = []
    for gt_file in files:
        split = gt_file.parent.parent.name
        truth = read_ground_truth(gt_file)
        for frame in truth.frames:
            path = tdcb_path(root, 'leftImg8bit', split, truth.sequence, frame.frame)
            by_track: dict[str, list] = {}
            for w in frame.wheels:
                by_track.setdefault(w.trackid, []).append(w)
            wheels = []
            for w in frame.wheels:
                mates = by_track[w.trackid]
                center = None
                if len(mates) == 2:
                    center = ((mates[0].ellipse.center_x + mates[1].ellipse.center_x) / 2,
                              (mates[0].ellipse.center_y + mates[1].ellipse.center_y) / 2)
                wheels.append((ellipse_bounding_box(w.ellipse), w.wheel, center,
                               w.visible_fraction))
            images.append(_image_from_wheels(path, f'{root}:{split}:{truth.sequence}', wheels,
                                             str(gt_file)))
    return images


def read_via_file(via_file: Path, images_dir: Path | None = None) -> list[LabelledImage]:
    """Images named in a VIA file (each image its own split group: real photos are independent)."""
    from cyclist_state_ros.data.via import read_via

    via_file = Path(via_file)
    folder = Path(images_dir) if images_dir else via_file.parent
    images = []
    for filename, regions in read_via(via_file).items():
        wheels = [(r.box, r.wheel, None, 1.0) for r in regions]
        images.append(_image_from_wheels(folder / filename, f'{via_file}:{filename}', wheels,
                                         str(via_file)))
    return images


def read_training_source(source: Path) -> list[LabelledImage]:
    """Any of the `--data` forms in the module docstring; errors name the source."""
    from cyclist_state_ros.data.tdcb import tdcb_dir

    source = Path(source)
    if source.is_file():
        return read_via_file(source)
    if not source.is_dir():
        raise FileNotFoundError(f'{source}: training data not found')
    if (source / 'groundtruth').is_dir():
        images = read_synthetic_root(source)
    elif (source / 'via').is_dir():
        images = []
        for via_file in sorted((source / 'via').glob(f'*/{VIA_NAME}')):
            split = via_file.parent.name
            images += read_via_file(via_file, tdcb_dir(source, 'leftImg8bit', split))
    elif (source / VIA_NAME).is_file():
        images = read_via_file(source / VIA_NAME)
    else:
        raise ValueError(f'{source}: neither a synthetic root (groundtruth/), a TDCB root with '
                         f'via/*/{VIA_NAME}, nor a folder with {VIA_NAME}')
    if not images:
        raise ValueError(f'{source}: no labelled images found')
    missing = [im.path for im in images if not im.path.is_file()]
    if missing:
        raise FileNotFoundError(f'{source}: {len(missing)} labelled image(s) missing, e.g. '
                                f'{missing[0]}')
    return images


def split_by_group(images: list[LabelledImage], val_fraction: float, seed: int,
                   ) -> tuple[list[LabelledImage], list[LabelledImage]]:
    """Hold out whole groups (sequences) so validation frames never neighbour training frames."""
    if not 0.0 <= val_fraction < 1.0:
        raise ValueError(f'val_fraction must be in [0, 1), got {val_fraction}')
    groups = sorted({im.group for im in images})
    rng = np.random.default_rng(seed)
    rng.shuffle(groups)
    n_val = int(round(val_fraction * len(groups)))
    if val_fraction > 0 and n_val == 0 and len(groups) > 1:
        n_val = 1
    val_groups = set(groups[:n_val])
    return ([im for im in images if im.group not in val_groups],
            [im for im in images if im.group in val_groups])


class ImageCache:
    """Decoded images kept as JPEG (quality 95) bytes: ~10x less memory than raw pixels, and a
    reduced-size decode when the crop scale allows it."""

    def __init__(self) -> None:
        self._store: dict[Path, tuple[bytes, int, int]] = {}

    def _encode(self, path: Path) -> tuple[bytes, int, int]:
        image = cv2.imread(str(path), cv2.IMREAD_COLOR)
        if image is None:
            raise ValueError(f'{path}: not a readable image')
        ok, data = cv2.imencode('.jpg', image, [cv2.IMWRITE_JPEG_QUALITY, 95])
        if not ok:
            raise ValueError(f'{path}: could not be re-encoded')
        return data.tobytes(), image.shape[1], image.shape[0]

    def size(self, path: Path) -> tuple[int, int]:
        if path not in self._store:
            self._store[path] = self._encode(path)
        _, w, h = self._store[path]
        return w, h

    def load(self, path: Path, min_scale: float) -> tuple[np.ndarray, float]:
        """BGR image decoded at 1/2 or 1/4 size when min_scale allows; returns (image, factor)."""
        if path not in self._store:
            self._store[path] = self._encode(path)
        data, w, _ = self._store[path]
        buf = np.frombuffer(data, dtype=np.uint8)
        if min_scale <= 0.25:
            flag, factor = cv2.IMREAD_REDUCED_COLOR_4, 0.25
        elif min_scale <= 0.5:
            flag, factor = cv2.IMREAD_REDUCED_COLOR_2, 0.5
        else:
            flag, factor = cv2.IMREAD_COLOR, 1.0
        image = cv2.imdecode(buf, flag)
        return image, image.shape[1] / w if factor != 1.0 else 1.0


@dataclass
class AugmentSettings:
    crop_width: int = 384
    crop_height: int = 192
    sigma_min: float = 0.3  # model-input px per px of a reference_width-wide frame
    sigma_max: float = 0.85
    reference_width: int = 2048
    wheel_focus: float = 0.75  # probability a crop is centred near a labelled wheel
    # Extra weight, when centring on a wheel, for near-edge-on ones (box width < THIN_WHEEL_RATIO
    # x height): they are a small share of wheels but most of the detector's misses.
    thin_focus: float = 0.0
    min_visible: float = 0.5  # less visible wheels are ignored (not demanded, not penalised)
    min_height_px: float = 3.0  # input px; smaller wheels are ignored
    flip: float = 0.5
    color: float = 0.9
    haze: float = 0.3
    gray: float = 0.1
    blur: float = 0.3
    noise: float = 0.4
    jpeg: float = 0.3

    def to_dict(self) -> dict:
        return dict(self.__dict__)


def _color_jitter(img: np.ndarray, rng: np.random.Generator, s: AugmentSettings) -> np.ndarray:
    out = img.astype(np.float32)
    if rng.random() < s.color:
        gains = rng.uniform(0.8, 1.2, size=3).astype(np.float32)
        contrast = rng.uniform(0.5, 1.4)
        brightness = rng.uniform(-40, 40)
        mean = out.mean()
        out = (out * gains - mean) * contrast + mean + brightness
        gray = out.mean(axis=2, keepdims=True)
        out = gray + (out - gray) * rng.uniform(0.3, 1.3)
        out = np.clip(out, 0, 255)
        gamma = math.exp(rng.uniform(math.log(0.6), math.log(1.6)))
        out = 255.0 * (out / 255.0) ** gamma
    if rng.random() < s.haze:
        # Fog and low sun wash out contrast toward a bright grey (as in real TDCB mornings).
        haze_color = rng.uniform(120, 230) * rng.uniform(0.9, 1.1, size=3)
        a = rng.uniform(0.1, 0.55)
        out = out * (1 - a) + haze_color.astype(np.float32) * a
    if rng.random() < s.gray:
        out = np.repeat(out.mean(axis=2, keepdims=True), 3, axis=2)
    return np.clip(out, 0, 255).astype(np.uint8)


def _degrade(img: np.ndarray, rng: np.random.Generator, s: AugmentSettings) -> np.ndarray:
    if rng.random() < s.blur:
        if rng.random() < 0.5:
            img = cv2.GaussianBlur(img, (0, 0), rng.uniform(0.3, 1.5))
        else:  # horizontal motion blur
            k = int(rng.integers(3, 8))
            kernel = np.zeros((k, k), np.float32)
            kernel[k // 2, :] = 1.0 / k
            img = cv2.filter2D(img, -1, kernel)
    if rng.random() < s.noise:
        noise = rng.normal(0.0, rng.uniform(2.0, 10.0), size=img.shape).astype(np.float32)
        img = np.clip(img.astype(np.float32) + noise, 0, 255).astype(np.uint8)
    if rng.random() < s.jpeg:
        ok, data = cv2.imencode('.jpg', img, [cv2.IMWRITE_JPEG_QUALITY, int(rng.integers(25, 90))])
        if ok:
            img = cv2.imdecode(data, cv2.IMREAD_COLOR)
    return img


THIN_WHEEL_RATIO = 0.35


def _focus_wheel(boxes: np.ndarray, thin_focus: float, rng: np.random.Generator) -> int:
    """Index into boxes of the wheel a crop centres on: uniform, thin boxes weighted
    1 + thin_focus."""
    if thin_focus <= 0.0:
        return int(rng.integers(len(boxes)))
    w, h = boxes[:, 2] - boxes[:, 0], boxes[:, 3] - boxes[:, 1]
    weight = 1.0 + thin_focus * (w < THIN_WHEEL_RATIO * h)
    return int(rng.choice(len(boxes), p=weight / weight.sum()))


@dataclass
class CropSampler:
    """Draws augmented (RGB crop, CropLabels) pairs from a list of labelled images."""

    images: list[LabelledImage]
    settings: AugmentSettings = field(default_factory=AugmentSettings)
    cache: ImageCache = field(default_factory=ImageCache)

    def __post_init__(self) -> None:
        if not self.images:
            raise ValueError('no training images')

    def sample(self, rng: np.random.Generator) -> tuple[np.ndarray, CropLabels]:
        s = self.settings
        item = self.images[int(rng.integers(len(self.images)))]
        width, height = self.cache.size(item.path)
        sigma = math.exp(rng.uniform(math.log(s.sigma_min), math.log(s.sigma_max)))
        f = sigma * s.reference_width / width  # input px per image px
        cw, ch = s.crop_width, s.crop_height
        # Crop window in image pixels.
        win_w, win_h = cw / f, ch / f
        wanted = np.flatnonzero(item.visible >= s.min_visible)
        if len(wanted) and rng.random() < s.wheel_focus:
            b = item.boxes[wanted[_focus_wheel(item.boxes[wanted], s.thin_focus, rng)]]
            cx = (b[0] + b[2]) / 2 + rng.uniform(-0.4, 0.4) * win_w
            cy = (b[1] + b[3]) / 2 + rng.uniform(-0.4, 0.4) * win_h
        else:
            cx, cy = rng.uniform(0, width), rng.uniform(0, height)
        x0 = float(np.clip(cx - win_w / 2, min(0.0, width - win_w), max(0.0, width - win_w)))
        y0 = float(np.clip(cy - win_h / 2, min(0.0, height - win_h), max(0.0, height - win_h)))
        image, factor = self.cache.load(item.path, f)
        # Source rows/cols in the decoded image, integral, clipped; the rest stays black padding.
        sx0, sy0 = int(math.floor(max(0.0, x0) * factor)), int(math.floor(max(0.0, y0) * factor))
        sx1 = int(math.ceil(min(width, x0 + win_w) * factor))
        sy1 = int(math.ceil(min(height, y0 + win_h) * factor))
        region = image[sy0:sy1, sx0:sx1]
        out_w = max(1, min(cw, int(round((sx1 - sx0) * f / factor))))
        out_h = max(1, min(ch, int(round((sy1 - sy0) * f / factor))))
        resized = resize_for_model(region, out_w, out_h)
        # Input px per image px (the region is in decoded px = image px x factor).
        fx, fy = out_w * factor / (sx1 - sx0), out_h * factor / (sy1 - sy0)
        # Place the resized region where it lies in the window (black where outside the image).
        ox = int(round((max(0.0, x0) - x0) * fx))
        oy = int(round((max(0.0, y0) - y0) * fy))
        crop = np.zeros((ch, cw, 3), dtype=np.uint8)
        pw, ph = min(out_w, cw - ox), min(out_h, ch - oy)
        crop[oy:oy + ph, ox:ox + pw] = resized[:ph, :pw]
        ax, ay = sx0 / factor - ox / fx, sy0 / factor - oy / fy  # image coordinate of crop (0, 0)
        # Labels are pixel-index coordinates (see rescale_pixel_coords): a sub-pixel error here
        # is a large IoU error on the 1-3 px wide boxes of edge-on wheels.
        boxes = rescale_pixel_coords(item.boxes, fx, fy, ax, ay)
        centers = rescale_pixel_coords(item.group_centers, fx, fy, ax, ay)
        if rng.random() < s.flip:
            # A mirrored bicycle still rides toward its front wheel: labels stay, x mirrors
            # (pixel index i -> cw - 1 - i).
            crop = crop[:, ::-1]
            boxes = np.stack([cw - 1 - boxes[:, 2], boxes[:, 1], cw - 1 - boxes[:, 0],
                              boxes[:, 3]], axis=1)
            centers = np.stack([cw - 1 - centers[:, 0], centers[:, 1]], axis=1)
        crop = _degrade(_color_jitter(np.ascontiguousarray(crop), rng, s), rng, s)
        labels = self._crop_labels(item, boxes, centers, cw, ch)
        return cv2.cvtColor(crop, cv2.COLOR_BGR2RGB), labels

    def _crop_labels(self, item: LabelledImage, boxes: np.ndarray, centers: np.ndarray,
                     cw: int, ch: int) -> CropLabels:
        s = self.settings
        ix = np.clip(np.minimum(boxes[:, 2], cw) - np.maximum(boxes[:, 0], 0), 0, None)
        iy = np.clip(np.minimum(boxes[:, 3], ch) - np.maximum(boxes[:, 1], 0), 0, None)
        area = np.maximum((boxes[:, 2] - boxes[:, 0]) * (boxes[:, 3] - boxes[:, 1]), 1e-9)
        inside = ix * iy / area
        touching = inside > 0
        positive = ((inside >= 0.8) & (item.visible >= s.min_visible)
                    & (boxes[:, 3] - boxes[:, 1] >= s.min_height_px))
        keep = touching
        return CropLabels(boxes=boxes[keep], wheel=item.wheel[keep].astype(int),
                          group_centers=centers[keep], ignore=~positive[keep])
