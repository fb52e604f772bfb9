"""Wheel-box evaluation: greedy one-to-one matching at IoU >= 0.5, precision / recall / F1.

Ground-truth wheels may be flagged `ignore` (too occluded or too small to demand): a detection on
one is neither a true nor a false positive, and a missed one is not a false negative.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from cyclist_state_ros.core.wheel_detector import box_iou

DEFAULT_IOU = 0.5


@dataclass
class BoxMatch:
    """Result of matching one image: pairs (detection, truth) and the counts."""

    pairs: list[tuple[int, int, float]]  # (detection index, truth index, IoU)
    true_positives: int
    false_positives: int
    false_negatives: int
    false_positive_indices: list[int]
    missed_truth_indices: list[int]


def match_boxes(det_boxes: np.ndarray, det_scores: np.ndarray, gt_boxes: np.ndarray,
                gt_ignore: np.ndarray | None = None, iou_threshold: float = DEFAULT_IOU,
                ) -> BoxMatch:
    """Greedy by descending score: each detection takes the free truth it overlaps most."""
    det_boxes = np.asarray(det_boxes, dtype=float).reshape(-1, 4)
    gt_boxes = np.asarray(gt_boxes, dtype=float).reshape(-1, 4)
    ignore = (np.zeros(len(gt_boxes), dtype=bool) if gt_ignore is None
              else np.asarray(gt_ignore, dtype=bool))
    iou = box_iou(det_boxes, gt_boxes)
    taken = np.zeros(len(gt_boxes), dtype=bool)
    pairs: list[tuple[int, int, float]] = []
    false_pos: list[int] = []
    for d in np.argsort(-np.asarray(det_scores, dtype=float), kind='stable'):
        candidates = np.where(~taken & ~ignore, iou[d], -1.0) if len(gt_boxes) else np.zeros(0)
        if len(candidates) and candidates.max() >= iou_threshold:
            g = int(np.argmax(candidates))
            taken[g] = True
            pairs.append((int(d), g, float(iou[d, g])))
        elif len(gt_boxes) and np.any(ignore & (iou[d] >= iou_threshold)):
            continue  # on a wheel nobody demands: neither right nor wrong
        else:
            false_pos.append(int(d))
    missed = [int(g) for g in np.flatnonzero(~taken & ~ignore)]
    return BoxMatch(pairs=pairs, true_positives=len(pairs), false_positives=len(false_pos),
                    false_negatives=len(missed), false_positive_indices=false_pos,
                    missed_truth_indices=missed)


@dataclass
class PrecisionRecall:
    true_positives: int = 0
    false_positives: int = 0
    false_negatives: int = 0

    def add(self, tp: int, fp: int, fn: int) -> None:
        self.true_positives += tp
        self.false_positives += fp
        self.false_negatives += fn

    @property
    def precision(self) -> float:
        n = self.true_positives + self.false_positives
        return self.true_positives / n if n else 1.0

    @property
    def recall(self) -> float:
        n = self.true_positives + self.false_negatives
        return self.true_positives / n if n else 1.0

    @property
    def f1(self) -> float:
        p, r = self.precision, self.recall
        return 2 * p * r / (p + r) if p + r > 0 else 0.0

    def to_dict(self) -> dict:
        return {'precision': self.precision, 'recall': self.recall, 'f1': self.f1,
                'true_positives': self.true_positives, 'false_positives': self.false_positives,
                'false_negatives': self.false_negatives}
