"""Wheel detection with a trained WheelNet: image in, WheelDetection boxes out (ROS-free).

Two passes per frame:
  base pass   the whole frame resized so it is `nominal_input_width` pixels wide (or by an explicit
              input_scale), for near and mid-range wheels;
  band pass   a horizontal band around the horizon at `band_factor` times that scale, for far
              wheels that are only a few pixels tall in the base pass.
Detections of the two passes are merged by size and IoU, then grouped into cyclists by the model's
wheel -> cyclist-centre vectors.

Weights file: torch `{'architecture': dict, 'state_dict': ...}` (.pt); beside it a JSON file with the
same stem holding the inference defaults and the record of how the model was trained.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass, fields, replace
import json
import math
import pickle
from pathlib import Path

import cv2
import numpy as np
import torch
import torch.nn.functional as F

from cyclist_state_ros.core.camera import rescale_pixel_coords
from cyclist_state_ros.core.types import WHEEL_FRONT, WHEEL_REAR, WHEEL_UNKNOWN, WheelDetection
from cyclist_state_ros.core.wheel_model import (STRIDE, WheelNet, WheelNetConfig, split_outputs)

PACKAGED_WEIGHTS = Path(__file__).resolve().parents[1] / 'models' / 'wheel_detector.pt'
ENCODINGS = ('bgr8', 'rgb8', 'mono8')
# Input normalisation shared by training and inference.
PIXEL_MEAN = 0.45
PIXEL_STD = 0.25
# Detections overlapping a better one by more than this are the same wheel. Same-pass doubled
# peaks were allowed up to 0.7 before: on the validation split every kept pair at IoU 0.5-0.7
# was one wheel twice (12 of 12 over validation and test), the two wheels of one bicycle
# overlapped at most 0.47; box F1 0.847 -> 0.854 (validation), 0.898 -> 0.903 (test).
DUPLICATE_IOU = 0.5


@dataclass
class DetectorSettings:
    """Inference settings. input_scale 0 = auto (frame resized to nominal_input_width)."""

    input_scale: float = 0.0
    nominal_input_width: int = 1024  # for a 2048 px frame: base pass at scale 0.5
    score_threshold: float = 0.5
    max_detections: int = 64
    band_top: float = 0.36  # horizon band for the far-wheel pass, fractions of the image height
    band_bottom: float = 0.62
    band_factor: float = 1.5  # band pass scale / base pass scale; <= 1 disables the band pass
    # Box height in base-pass pixels under which the band pass decides. 24 was chosen on the
    # validation split (F1 0.622 at 16, 0.643 at 24, 0.646 at 32): the band pass's finer grid
    # localises the 1-3 px wide boxes of edge-on wheels better.
    small_wheel_px: float = 24.0
    front_margin: float = 0.15  # |p_front - 0.5| below this -> WHEEL_UNKNOWN
    group_tolerance: float = 0.6  # cyclist centres within this x wheel size belong together
    device: str = 'cpu'
    # torch CPU threads. 1 by default: a multi-threaded forward pass stalls badly (x5-x20) when
    # other processes (the ellipse fitter, the predictor) hold the cores, a single thread does not.
    num_threads: int = 1

    def validate(self) -> None:
        if not (self.input_scale == 0.0 or 0.02 <= self.input_scale <= 4.0):
            raise ValueError(f'input_scale must be 0 (auto) or in [0.02, 4], got {self.input_scale}')
        if not 64 <= self.nominal_input_width <= 4096:
            raise ValueError(f'nominal_input_width must be in [64, 4096], got '
                             f'{self.nominal_input_width}')
        if not 0.0 < self.score_threshold < 1.0:
            raise ValueError(f'score_threshold must be in (0, 1), got {self.score_threshold}')
        if not 1 <= self.max_detections <= 1000:
            raise ValueError(f'max_detections must be in [1, 1000], got {self.max_detections}')
        if not 0.0 <= self.band_top < self.band_bottom <= 1.0:
            raise ValueError(f'band rows must satisfy 0 <= band_top < band_bottom <= 1, got '
                             f'{self.band_top}, {self.band_bottom}')
        if not 1.0 <= self.small_wheel_px <= 512.0:
            raise ValueError(f'small_wheel_px must be in [1, 512], got {self.small_wheel_px}')
        if not 1 <= self.num_threads <= 64:
            raise ValueError(f'num_threads must be in [1, 64], got {self.num_threads}')
        if self.device not in ('cpu', 'cuda') and not self.device.startswith('cuda:'):
            raise ValueError(f"device must be 'cpu', 'cuda' or 'cuda:N', got {self.device!r}")

    @classmethod
    def from_dict(cls, data: dict) -> 'DetectorSettings':
        known = {f.name for f in fields(cls)}
        return cls(**{k: v for k, v in data.items() if k in known})


def image_to_rgb(image: np.ndarray, encoding: str = 'bgr8') -> np.ndarray:
    """(H, W, 3) bgr8/rgb8 or (H, W) / (H, W, 1) mono8 uint8 -> (H, W, 3) RGB uint8."""
    if not isinstance(image, np.ndarray):
        raise ValueError(f'image must be a numpy array, got {type(image).__name__}')
    if image.dtype != np.uint8:
        raise ValueError(f'image must be uint8, got {image.dtype}')
    if encoding not in ENCODINGS:
        raise ValueError(f'image encoding must be one of {ENCODINGS}, got {encoding!r}')
    if encoding == 'mono8':
        if image.ndim == 3 and image.shape[2] == 1:
            image = image[:, :, 0]
        if image.ndim != 2:
            raise ValueError(f'mono8 image must be (H, W), got shape {image.shape}')
        if image.shape[0] < 8 or image.shape[1] < 8:
            raise ValueError(f'image too small for detection: {image.shape[1]}x{image.shape[0]}')
        return cv2.cvtColor(np.ascontiguousarray(image), cv2.COLOR_GRAY2RGB)
    if image.ndim != 3 or image.shape[2] != 3:
        raise ValueError(f'{encoding} image must be (H, W, 3), got shape {image.shape}')
    if image.shape[0] < 8 or image.shape[1] < 8:
        raise ValueError(f'image too small for detection: {image.shape[1]}x{image.shape[0]}')
    image = np.ascontiguousarray(image)  # e.g. an rgb8 message viewed as BGR with a -1 stride
    return cv2.cvtColor(image, cv2.COLOR_BGR2RGB) if encoding == 'bgr8' else image


def resize_for_model(image: np.ndarray, width: int, height: int) -> np.ndarray:
    """The one resampling used in training and inference (area when shrinking: no aliasing)."""
    shrink = width < image.shape[1]
    return cv2.resize(image, (width, height),
                      interpolation=cv2.INTER_AREA if shrink else cv2.INTER_LINEAR)


def pad_to_multiple(image: np.ndarray, multiple: int) -> np.ndarray:
    h, w = image.shape[:2]
    ph, pw = (-h) % multiple, (-w) % multiple
    if ph == 0 and pw == 0:
        return image
    return cv2.copyMakeBorder(image, 0, ph, 0, pw, cv2.BORDER_CONSTANT, value=0)


def to_tensor(images_rgb: np.ndarray) -> torch.Tensor:
    """(B, H, W, 3) or (H, W, 3) uint8 RGB -> normalised (B, 3, H, W) float32."""
    arr = images_rgb if images_rgb.ndim == 4 else images_rgb[None]
    t = torch.from_numpy(np.ascontiguousarray(arr)).permute(0, 3, 1, 2).float()
    return (t * (1.0 / 255.0) - PIXEL_MEAN) * (1.0 / PIXEL_STD)


@dataclass
class RawDetections:
    """Decoded peaks of one pass, in the pass's input pixels. All arrays have length N."""

    boxes: np.ndarray  # (N, 4) x_min y_min x_max y_max
    scores: np.ndarray  # (N,)
    p_front: np.ndarray  # (N,)
    group_centers: np.ndarray  # (N, 2) predicted cyclist centre (x, y)

    @classmethod
    def empty(cls) -> 'RawDetections':
        return cls(np.zeros((0, 4)), np.zeros(0), np.zeros(0), np.zeros((0, 2)))

    def to_frame(self, sx: float, sy: float, y0: float) -> 'RawDetections':
        """Map pass-input pixels back to the frame (input = frame * (sx, sy) after a y0 row crop)."""
        back = dict(scale_x=1.0 / sx, scale_y=1.0 / sy, origin_y=-y0 * sy)
        return RawDetections(rescale_pixel_coords(self.boxes, **back), self.scores, self.p_front,
                             rescale_pixel_coords(self.group_centers, **back))

    def select(self, mask: np.ndarray) -> 'RawDetections':
        return RawDetections(self.boxes[mask], self.scores[mask], self.p_front[mask],
                             self.group_centers[mask])

    @staticmethod
    def concat(parts: list['RawDetections']) -> 'RawDetections':
        return RawDetections(np.concatenate([p.boxes for p in parts]),
                             np.concatenate([p.scores for p in parts]),
                             np.concatenate([p.p_front for p in parts]),
                             np.concatenate([p.group_centers for p in parts]))


def decode_outputs(out: torch.Tensor, score_threshold: float, max_detections: int,
                   ) -> list[RawDetections]:
    """Head output (B, 8, h, w) -> per-image peaks above threshold (3x3 local maxima), best first."""
    heads = split_outputs(out)
    heat = torch.sigmoid(heads.heatmap_logit[:, 0])
    peaks = heat == F.max_pool2d(heat[:, None], 3, stride=1, padding=1)[:, 0]
    heat = torch.where(peaks, heat, torch.zeros_like(heat))
    b, h, w = heat.shape
    k = min(max_detections, h * w)
    scores, idx = heat.reshape(b, -1).topk(k, dim=1)
    results = []
    for i in range(b):
        keep = scores[i] >= score_threshold
        sel = idx[i][keep]
        sc = scores[i][keep]
        ys = torch.div(sel, w, rounding_mode='floor')
        xs = sel % w
        off = heads.offset[i, :, ys, xs]
        size = torch.exp(heads.log_size[i, :, ys, xs].clamp(-4.0, 6.0)) * STRIDE
        cx = (xs.float() + off[0]) * STRIDE
        cy = (ys.float() + off[1]) * STRIDE
        boxes = torch.stack([cx - size[0] / 2, cy - size[1] / 2,
                             cx + size[0] / 2, cy + size[1] / 2], dim=1)
        extent = torch.maximum(size[0], size[1])
        grp = heads.group[i, :, ys, xs]
        centers = torch.stack([cx + grp[0] * extent, cy + grp[1] * extent], dim=1)
        p_front = torch.sigmoid(heads.front_logit[i, 0, ys, xs])
        results.append(RawDetections(boxes.cpu().double().numpy(), sc.cpu().double().numpy(),
                                     p_front.cpu().double().numpy(),
                                     centers.cpu().double().numpy()))
    return results


def box_intersection(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(N, 4) x (M, 4) boxes -> (N, M) intersection areas."""
    a = np.asarray(a, dtype=float).reshape(-1, 4)
    b = np.asarray(b, dtype=float).reshape(-1, 4)
    ix = np.clip(np.minimum(a[:, None, 2], b[None, :, 2]) - np.maximum(a[:, None, 0], b[None, :, 0]),
                 0, None)
    iy = np.clip(np.minimum(a[:, None, 3], b[None, :, 3]) - np.maximum(a[:, None, 1], b[None, :, 1]),
                 0, None)
    return ix * iy


def box_iou(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(N, 4) x (M, 4) boxes -> (N, M) IoU."""
    a = np.asarray(a, dtype=float).reshape(-1, 4)
    b = np.asarray(b, dtype=float).reshape(-1, 4)
    inter = box_intersection(a, b)
    area_a = (a[:, 2] - a[:, 0]) * (a[:, 3] - a[:, 1])
    area_b = (b[:, 2] - b[:, 0]) * (b[:, 3] - b[:, 1])
    union = area_a[:, None] + area_b[None, :] - inter
    return np.where(union > 0, inter / np.maximum(union, 1e-12), 0.0)


def group_cyclists(boxes: np.ndarray, centers: np.ndarray, tolerance: float) -> np.ndarray:
    """Cyclist index per wheel: mutual-nearest pairs whose predicted cyclist centres agree.

    Two wheels are one cyclist when each is the other's closest candidate and their predicted
    centres lie within tolerance x the larger wheel's box size. A wheel left alone is a cyclist of its
    own (one visible wheel). Returns (N,) int indices 0..K-1 in order of first appearance.
    """
    n = len(boxes)
    index = np.full(n, -1, dtype=int)
    if n == 0:
        return index
    extent = np.maximum(boxes[:, 2] - boxes[:, 0], boxes[:, 3] - boxes[:, 1])
    dist = np.linalg.norm(centers[:, None, :] - centers[None, :, :], axis=2)
    limit = tolerance * np.maximum(extent[:, None], extent[None, :])
    # Two wheels of one bicycle never have near-identical boxes (that is one wheel found twice).
    cost = np.where((dist <= limit) & (box_iou(boxes, boxes) < 0.8), dist / limit, np.inf)
    np.fill_diagonal(cost, np.inf)
    best = np.argmin(cost, axis=1)
    next_index = 0
    for i in range(n):
        if index[i] >= 0:
            continue
        j = best[i]
        if np.isfinite(cost[i, j]) and best[j] == i and index[j] < 0:
            index[i] = index[j] = next_index
        else:
            index[i] = next_index
        next_index += 1
    return index


def wheel_labels(p_front: np.ndarray, groups: np.ndarray, margin: float) -> np.ndarray:
    """WHEEL_* per detection; the two wheels of one cyclist get opposite labels."""
    labels = np.where(p_front >= 0.5 + margin, WHEEL_FRONT,
                      np.where(p_front <= 0.5 - margin, WHEEL_REAR, WHEEL_UNKNOWN))
    for g in np.unique(groups):
        members = np.flatnonzero(groups == g)
        if len(members) != 2:
            continue
        i, j = members
        diff = p_front[i] - p_front[j]
        if abs(diff) < margin:
            labels[i] = labels[j] = WHEEL_UNKNOWN
        else:
            front, rear = (i, j) if diff > 0 else (j, i)
            labels[front], labels[rear] = WHEEL_FRONT, WHEEL_REAR
    return labels


def load_model_file(weights: Path) -> tuple[WheelNet, dict]:
    """A WheelNet and its JSON config (empty dict when the JSON beside the weights is absent)."""
    weights = Path(weights)
    if not weights.is_file():
        raise FileNotFoundError(f'{weights}: wheel detector weights not found')
    try:
        blob = torch.load(weights, map_location='cpu', weights_only=True)
        arch = WheelNetConfig.from_dict(blob['architecture'])
        model = WheelNet(arch)
        model.load_state_dict(blob['state_dict'])
    except (KeyError, RuntimeError, TypeError, ValueError, EOFError, OSError,
            pickle.UnpicklingError) as exc:
        raise ValueError(f'{weights}: not a wheel detector weights file ({type(exc).__name__}: '
                         f'{exc})') from None
    config_path = weights.with_suffix('.json')
    config: dict = {}
    if config_path.is_file():
        try:
            config = json.loads(config_path.read_text())
        except json.JSONDecodeError as exc:
            raise ValueError(f'{config_path}: malformed detector config ({exc})') from None
    return model, config


class WheelDetector:
    """Loads weights + config once; detect(image) -> list[WheelDetection] in frame pixels."""

    def __init__(self, weights: str | Path | None = None, model: WheelNet | None = None,
                 **overrides) -> None:
        config: dict = {}
        if model is None:
            path = Path(weights) if weights else PACKAGED_WEIGHTS
            model, config = load_model_file(path)
            self.weights_path: Path | None = path
        else:
            self.weights_path = None
        self.config = config
        settings = DetectorSettings.from_dict(config.get('inference', {}))
        self.settings = replace(settings, **{k: v for k, v in overrides.items() if v is not None})
        self.settings.validate()
        if self.settings.device.startswith('cuda') and not torch.cuda.is_available():
            raise ValueError(f'device {self.settings.device!r} requested but CUDA is not available')
        if self.settings.device == 'cpu':
            torch.set_num_threads(self.settings.num_threads)
        self.device = torch.device(self.settings.device)
        self.model = model.to(self.device).eval()

    def pass_geometry(self, width: int, height: int) -> list[tuple[float, int, int, int, int]]:
        """Per pass: (scale, y0, y1, input width, input height) over frame rows y0..y1."""
        s = self.settings
        base = s.input_scale if s.input_scale > 0 else s.nominal_input_width / width
        passes = [(base, 0, height, max(32, round(width * base)), max(32, round(height * base)))]
        if s.band_factor > 1.0:
            scale = base * s.band_factor
            y0, y1 = int(s.band_top * height), int(math.ceil(s.band_bottom * height))
            # Grow the band to a whole number of 32-row input blocks (no padding work wasted).
            rows_in = int(math.ceil((y1 - y0) * scale / 32.0)) * 32
            rows = min(height, int(math.ceil(rows_in / scale)))
            y0 = max(0, min(y0 - (rows - (y1 - y0)) // 2, height - rows))
            passes.append((scale, y0, y0 + rows, max(32, round(width * scale)),
                           max(32, round(rows * scale))))
        return passes

    @torch.inference_mode()
    def detect(self, image: np.ndarray, encoding: str = 'bgr8') -> list[WheelDetection]:
        rgb = image_to_rgb(image, encoding)
        height, width = rgb.shape[:2]
        s = self.settings
        parts = []
        passes = self.pass_geometry(width, height)
        for k, (scale, y0, y1, w_in, h_in) in enumerate(passes):
            region = rgb[y0:y1]
            inp = pad_to_multiple(resize_for_model(region, w_in, h_in), WheelNet.input_multiple())
            out = self.model(to_tensor(inp).to(self.device))
            raw = decode_outputs(out, s.score_threshold, s.max_detections)[0]
            sx, sy = w_in / region.shape[1], h_in / region.shape[0]
            raw = raw.to_frame(sx, sy, y0)
            heights_base = (raw.boxes[:, 3] - raw.boxes[:, 1]) * passes[0][0]
            if k == 0 and len(passes) > 1:
                # Small wheels inside the band are left to the band pass.
                in_band = ((raw.boxes[:, 1] >= passes[1][1]) & (raw.boxes[:, 3] <= passes[1][2]))
                raw = raw.select(~in_band | (heights_base >= 0.75 * s.small_wheel_px))
            elif k == 1:
                # The band pass sees only cut-off views of large wheels or wheels at its edges.
                margin = 2.0 / scale
                inside = ((raw.boxes[:, 1] >= y0 + margin) | (y0 == 0)) & \
                         ((raw.boxes[:, 3] <= y1 - margin) | (y1 == height))
                raw = raw.select(inside & (heights_base < s.small_wheel_px / 0.75))
            parts.append((k, raw))
        merged = self._merge(parts)
        order = np.argsort(-merged.scores, kind='stable')[:s.max_detections]
        merged = merged.select(order)
        merged.boxes[:, [0, 2]] = merged.boxes[:, [0, 2]].clip(0, width)
        merged.boxes[:, [1, 3]] = merged.boxes[:, [1, 3]].clip(0, height)
        groups = group_cyclists(merged.boxes, merged.group_centers, s.group_tolerance)
        labels = wheel_labels(merged.p_front, groups, s.front_margin)
        return [WheelDetection(x_min=float(b[0]), y_min=float(b[1]), x_max=float(b[2]),
                               y_max=float(b[3]), score=float(sc), wheel=int(lab),
                               cyclist_index=int(g))
                for b, sc, lab, g in zip(merged.boxes, merged.scores, labels, groups)]

    @staticmethod
    def _merge(parts: list[tuple[int, RawDetections]]) -> RawDetections:
        """Union of the passes, best score first, dropping
        - a box overlapping a kept one (IoU > DUPLICATE_IOU): the same wheel seen twice, by
          the other pass or as a doubled peak of the same pass;
        - a box mostly inside a kept box at most half its area: the hub or rim of that wheel
          (the two wheels of one bicycle never nest like that, even seen from the front).
        """
        if not parts:
            return RawDetections.empty()
        all_dets = RawDetections.concat([p for _, p in parts])
        order = np.argsort(-all_dets.scores, kind='stable')
        boxes = all_dets.boxes
        iou = box_iou(boxes, boxes)
        area = np.maximum((boxes[:, 2] - boxes[:, 0]) * (boxes[:, 3] - boxes[:, 1]), 1e-9)
        inside = box_intersection(boxes, boxes) / area[None, :]  # [i, j]: box j's share in i
        keep = np.ones(len(order), dtype=bool)
        for rank, i in enumerate(order):
            if not keep[i]:
                continue
            later = order[rank + 1:]
            nested = (inside[i, later] > 0.7) & (area[later] <= 0.5 * area[i])
            keep[later[(iou[i, later] > DUPLICATE_IOU) | nested]] = False
        return all_dets.select(keep)

    def describe(self) -> dict:
        """Settings and where the weights came from (for logs and evaluation JSON)."""
        return {'weights': str(self.weights_path) if self.weights_path else None,
                'settings': asdict(self.settings),
                'training': self.config.get('training', {})}
