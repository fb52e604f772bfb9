"""Ellipse-detection evaluation: overlap of filled ellipses, one-to-one matching, P/R/F, gt files.

The protocol is the standard one of the ellipse-detection literature (Prasad et al. 2012,
Fornaciari et al. 2014): a detection matches a ground-truth ellipse when the overlap ratio
(area of intersection / area of union of the two filled ellipses) is at least a threshold, 0.8 by
default; each ground-truth ellipse matches at most one detection.

Ground-truth files (`gt_<image file name>.txt`, e.g. `gt_002_0038.jpg.txt`): first line N, then N
lines `xc yc a b theta`. Checked against ../shared/data/ellipse_bench (drawn over the images, and
against three detectors' centres):
- a and b are semi-axes in pixels (either may be the larger one); theta is in radians from image
  +x toward image +y (y down), i.e. the Ellipse convention (normalised through Ellipse: a >= b,
  angle in [0, pi)).
- xc, yc are 1-based (MATLAB) pixel coordinates: the centres of all three detectors (ours and both
  OpenCV ones, 0-based like every OpenCV/numpy coordinate) sit at gt - (1.0, 0.9) px on average
  over the 20 matched ellipses. The reader therefore subtracts 1 (one_based=True, the default)
  and the writer adds it back, so files stay in the benchmark's convention and Ellipse values are
  0-based (pixel centres at integers) everywhere in the project.
"""
from __future__ import annotations

from dataclasses import dataclass, field
import math
from pathlib import Path
from typing import Sequence

import numpy as np

from cyclist_state_ros.core.ellipse import ellipse_bounding_box
from cyclist_state_ros.core.types import Ellipse

DEFAULT_OVERLAP = 0.8
CURVE_THRESHOLDS = tuple(round(0.5 + 0.05 * i, 2) for i in range(10))  # 0.5 .. 0.95


def _inside(ellipse: Ellipse, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    c, s = math.cos(ellipse.angle), math.sin(ellipse.angle)
    dx, dy = x - ellipse.center_x, y - ellipse.center_y
    u = (c * dx + s * dy) / ellipse.semi_major
    v = (-s * dx + c * dy) / ellipse.semi_minor
    return u * u + v * v <= 1.0


def ellipse_overlap(first: Ellipse, second: Ellipse, samples_per_minor_axis: int = 40) -> float:
    """Area of intersection / area of union of two filled ellipses, by rasterising.

    The sampling grid spans the intersection of the two bounding boxes (outside it nothing can be
    in the intersection) with a step of (smaller semi-minor axis / samples_per_minor_axis), capped
    at 1500 x 1500 samples; the union comes from the exact areas. The error is well under 0.005
    for the ratios near the 0.8 threshold.
    """
    if min(first.semi_minor, second.semi_minor) <= 0.0:
        return 0.0
    b1, b2 = ellipse_bounding_box(first), ellipse_bounding_box(second)
    x0, y0 = max(b1[0], b2[0]), max(b1[1], b2[1])
    x1, y1 = min(b1[2], b2[2]), min(b1[3], b2[3])
    area1 = math.pi * first.semi_major * first.semi_minor
    area2 = math.pi * second.semi_major * second.semi_minor
    if x1 <= x0 or y1 <= y0:
        return 0.0
    step = min(first.semi_minor, second.semi_minor) / samples_per_minor_axis
    nx = int(min(1500, max(2, math.ceil((x1 - x0) / step))))
    ny = int(min(1500, max(2, math.ceil((y1 - y0) / step))))
    # Cell centres of an nx x ny grid over the box.
    xs = x0 + (np.arange(nx) + 0.5) * ((x1 - x0) / nx)
    ys = y0 + (np.arange(ny) + 0.5) * ((y1 - y0) / ny)
    gx, gy = np.meshgrid(xs, ys)
    both = _inside(first, gx, gy) & _inside(second, gx, gy)
    intersection = float(both.mean()) * (x1 - x0) * (y1 - y0)
    union = area1 + area2 - intersection
    return float(intersection / union) if union > 0.0 else 0.0


def overlap_matrix(detections: Sequence[Ellipse], truths: Sequence[Ellipse]) -> np.ndarray:
    """(n_detections, n_truths) overlap ratios."""
    out = np.zeros((len(detections), len(truths)))
    for i, det in enumerate(detections):
        for j, gt in enumerate(truths):
            out[i, j] = ellipse_overlap(det, gt)
    return out


def match_greedy(overlaps: np.ndarray, threshold: float) -> list[tuple[int, int, float]]:
    """One-to-one (detection, truth, overlap) matches, greedily by decreasing overlap >= threshold.
    """
    overlaps = np.asarray(overlaps, dtype=float)
    if overlaps.size == 0:
        return []
    det_idx, gt_idx = np.nonzero(overlaps >= threshold)
    order = np.argsort(-overlaps[det_idx, gt_idx], kind='stable')
    used_det: set[int] = set()
    used_gt: set[int] = set()
    matches = []
    for k in order:
        d, g = int(det_idx[k]), int(gt_idx[k])
        if d in used_det or g in used_gt:
            continue
        used_det.add(d)
        used_gt.add(g)
        matches.append((d, g, float(overlaps[d, g])))
    return matches


@dataclass
class DetectionScore:
    """Counts at one overlap threshold; precision/recall/F follow from them."""

    threshold: float
    n_true_positive: int = 0
    n_detected: int = 0
    n_gt: int = 0

    @property
    def precision(self) -> float:
        return self.n_true_positive / self.n_detected if self.n_detected else 0.0

    @property
    def recall(self) -> float:
        return self.n_true_positive / self.n_gt if self.n_gt else 0.0

    @property
    def f_measure(self) -> float:
        p, r = self.precision, self.recall
        return 2.0 * p * r / (p + r) if p + r > 0.0 else 0.0

    def as_dict(self) -> dict:
        return {'threshold': self.threshold, 'precision': self.precision, 'recall': self.recall,
                'f_measure': self.f_measure, 'n_true_positive': self.n_true_positive,
                'n_detected': self.n_detected, 'n_gt': self.n_gt}


@dataclass
class DetectionEvaluation:
    """Accumulates images; scores at the main threshold and along CURVE_THRESHOLDS (counts summed
    over images)."""

    threshold: float = DEFAULT_OVERLAP
    curve_thresholds: tuple[float, ...] = CURVE_THRESHOLDS
    scores: dict[float, DetectionScore] = field(default_factory=dict)

    def __post_init__(self) -> None:
        for t in (self.threshold, *self.curve_thresholds):
            self.scores.setdefault(t, DetectionScore(t))

    def add_image(self, detections: Sequence[Ellipse], truths: Sequence[Ellipse]
                  ) -> list[tuple[int, int, float]]:
        """Adds one image; returns its matches at the main threshold."""
        overlaps = overlap_matrix(detections, truths)
        main = []
        for t, score in self.scores.items():
            matches = match_greedy(overlaps, t)
            score.n_true_positive += len(matches)
            score.n_detected += len(detections)
            score.n_gt += len(truths)
            if t == self.threshold:
                main = matches
        return main

    @property
    def main(self) -> DetectionScore:
        return self.scores[self.threshold]

    def curve(self) -> list[dict]:
        return [self.scores[t].as_dict() for t in self.curve_thresholds]


def gt_file_name(image_name: str) -> str:
    """gt_<image file name>.txt, the benchmark's naming (image name with its extension)."""
    return f'gt_{image_name}.txt'


def read_gt_file(path: str | Path, one_based: bool = True) -> list[Ellipse]:
    """Ellipses of one gt_<image>.txt file, in 0-based pixel coordinates (see module docstring)."""
    path = Path(path)
    lines = [ln.strip() for ln in path.read_text().splitlines()]
    lines = [ln for ln in lines if ln]
    if not lines:
        raise ValueError(f'{path}: empty ground-truth file (expected a count N on the first line)')
    try:
        count = int(float(lines[0]))
    except ValueError:
        raise ValueError(f'{path}: first line {lines[0]!r} is not an ellipse count') from None
    if count < 0 or len(lines) - 1 < count:
        raise ValueError(f'{path}: says {count} ellipses but has {len(lines) - 1} lines after it')
    ellipses = []
    for number, line in enumerate(lines[1:1 + count], start=2):
        fields = line.replace(',', ' ').split()
        try:
            xc, yc, a, b, theta = (float(v) for v in fields[:5])
        except ValueError:
            raise ValueError(f'{path}:{number}: expected "xc yc a b theta", '
                             f'got {line!r}') from None
        if len(fields) < 5 or not (a > 0 and b > 0) or not all(
                math.isfinite(v) for v in (xc, yc, a, b, theta)):
            raise ValueError(f'{path}:{number}: expected "xc yc a b theta" with a, b > 0, '
                             f'got {line!r}')
        shift = 1.0 if one_based else 0.0
        ellipses.append(Ellipse(xc - shift, yc - shift, a, b, theta))
    return ellipses


def write_gt_file(path: str | Path, ellipses: Sequence[Ellipse], one_based: bool = True) -> None:
    """Writes 0-based ellipses in the gt_<image>.txt format (1-based centres, a >= b, theta in
    [0, pi)), the inverse of read_gt_file."""
    shift = 1.0 if one_based else 0.0
    rows = [str(len(ellipses))]
    rows += [f'{e.center_x + shift:.4f} {e.center_y + shift:.4f} {e.semi_major:.4f} '
             f'{e.semi_minor:.4f} {e.angle:.6f}' for e in ellipses]
    Path(path).write_text('\n'.join(rows) + '\n')
