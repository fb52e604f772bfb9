"""Training targets for WheelNet and its loss (CenterNet-style, see core/wheel_model.py).

A labelled crop is a set of wheel boxes in the crop's input pixels with a front/rear label
(WHEEL_UNKNOWN when not known), the cyclist centre each wheel belongs to (NaN when not known) and an
`ignore` flag for wheels that are too occluded or too small to demand (neither positive nor
negative: the heatmap loss is switched off over their boxes).
"""
from __future__ import annotations

from dataclasses import dataclass
import math

import numpy as np
import torch
import torch.nn.functional as F

from cyclist_state_ros.core.types import WHEEL_FRONT, WHEEL_REAR
from cyclist_state_ros.core.wheel_model import STRIDE, split_outputs


@dataclass
class CropLabels:
    """Wheels of one training crop, input pixels. All arrays have length N."""

    boxes: np.ndarray  # (N, 4) x_min y_min x_max y_max
    wheel: np.ndarray  # (N,) WHEEL_*
    group_centers: np.ndarray  # (N, 2) cyclist centre (x, y), NaN when unknown
    ignore: np.ndarray  # (N,) bool

    @classmethod
    def empty(cls) -> 'CropLabels':
        return cls(np.zeros((0, 4)), np.zeros(0, dtype=int), np.zeros((0, 2)),
                   np.zeros(0, dtype=bool))


@dataclass
class BatchTargets:
    """Dense heatmap targets + sparse regression targets at each positive wheel's centre cell."""

    heatmap: torch.Tensor  # (B, h, w) gaussian peaks in [0, 1]
    heatmap_weight: torch.Tensor  # (B, h, w) 0 over ignored wheels, else 1
    batch_index: torch.Tensor  # (K,) long
    cell_y: torch.Tensor  # (K,) long
    cell_x: torch.Tensor  # (K,) long
    log_size: torch.Tensor  # (K, 2) log of box (w, h) in cells
    offset: torch.Tensor  # (K, 2) sub-cell centre
    front: torch.Tensor  # (K,) 1 front, 0 rear
    front_mask: torch.Tensor  # (K,) 1 where front/rear is known
    group: torch.Tensor  # (K, 2) (cyclist centre - wheel centre) / wheel box's larger side
    group_mask: torch.Tensor  # (K,) 1 where the cyclist centre is known


def gaussian_sigma(size_cells: np.ndarray) -> np.ndarray:
    """Peak spread per axis: about a sixth of the wheel's extent, never below half a cell."""
    return np.maximum(0.5, 0.16 * size_cells)


def encode_crop(labels: CropLabels, grid_h: int, grid_w: int,
                ) -> tuple[np.ndarray, np.ndarray, list[tuple]]:
    """One crop -> (heatmap (h, w), weight (h, w), positives [(y, x, logw, logh, ox, oy, front,
    front_known, gx, gy, group_known)])."""
    heat = np.zeros((grid_h, grid_w), dtype=np.float32)
    weight = np.ones((grid_h, grid_w), dtype=np.float32)
    positives: list[tuple] = []
    ys_all = np.arange(grid_h, dtype=np.float32)[:, None]
    xs_all = np.arange(grid_w, dtype=np.float32)[None, :]
    for box, ign in zip(labels.boxes, labels.ignore):
        if ign:
            x0, y0 = int(math.floor(box[0] / STRIDE)), int(math.floor(box[1] / STRIDE))
            x1, y1 = int(math.ceil(box[2] / STRIDE)), int(math.ceil(box[3] / STRIDE))
            weight[max(0, y0):max(0, y1), max(0, x0):max(0, x1)] = 0.0
    for i in np.flatnonzero(~labels.ignore):
        box = labels.boxes[i]
        w_c = max((box[2] - box[0]) / STRIDE, 1e-3)
        h_c = max((box[3] - box[1]) / STRIDE, 1e-3)
        cx, cy = (box[0] + box[2]) / 2 / STRIDE, (box[1] + box[3]) / 2 / STRIDE
        ix, iy = int(math.floor(cx)), int(math.floor(cy))
        if not (0 <= ix < grid_w and 0 <= iy < grid_h):
            continue
        sx, sy = gaussian_sigma(np.array([w_c, h_c]))
        # Peak at the centre cell exactly 1 (cell centres sit at integer + 0.5 in cell units).
        dx = xs_all - ix
        dy = ys_all - iy
        heat = np.maximum(heat, np.exp(-(dx * dx) / (2 * sx * sx) - (dy * dy) / (2 * sy * sy)))
        weight[iy, ix] = 1.0
        wheel = int(labels.wheel[i])
        gc = labels.group_centers[i]
        known = bool(np.all(np.isfinite(gc)))
        extent = max(w_c, h_c) * STRIDE
        gx = (gc[0] - cx * STRIDE) / extent if known else 0.0
        gy = (gc[1] - cy * STRIDE) / extent if known else 0.0
        positives.append((iy, ix, math.log(w_c), math.log(h_c), cx - ix, cy - iy,
                          1.0 if wheel == WHEEL_FRONT else 0.0,
                          1.0 if wheel in (WHEEL_FRONT, WHEEL_REAR) else 0.0,
                          gx, gy, 1.0 if known else 0.0))
    # Positive peaks keep their weight even inside an ignored neighbour's box.
    weight = np.maximum(weight, (heat > 0.5).astype(np.float32))
    return heat, weight, positives


def encode_batch(labels: list[CropLabels], grid_h: int, grid_w: int) -> BatchTargets:
    heats, weights, rows = [], [], []
    for b, lab in enumerate(labels):
        heat, weight, pos = encode_crop(lab, grid_h, grid_w)
        heats.append(heat)
        weights.append(weight)
        rows.extend((b,) + p for p in pos)
    table = np.array(rows, dtype=np.float64).reshape(-1, 12)
    f = lambda cols: torch.from_numpy(table[:, cols].astype(np.float32))  # noqa: E731
    return BatchTargets(
        heatmap=torch.from_numpy(np.stack(heats)), heatmap_weight=torch.from_numpy(np.stack(weights)),
        batch_index=torch.from_numpy(table[:, 0].astype(np.int64)),
        cell_y=torch.from_numpy(table[:, 1].astype(np.int64)),
        cell_x=torch.from_numpy(table[:, 2].astype(np.int64)),
        log_size=f([3, 4]), offset=f([5, 6]), front=f(7), front_mask=f(8), group=f([9, 10]),
        group_mask=f(11))


@dataclass
class LossParts:
    total: torch.Tensor
    heatmap: float
    size: float
    offset: float
    front: float
    group: float


def focal_heatmap_loss(logit: torch.Tensor, target: torch.Tensor, weight: torch.Tensor,
                       ) -> torch.Tensor:
    """CenterNet's penalty-reduced focal loss, normalised by the number of peaks."""
    logit = logit.clamp(-12.0, 12.0)
    p = torch.sigmoid(logit)
    log_p = F.logsigmoid(logit)
    log_1p = F.logsigmoid(-logit)
    pos = (target >= 0.999).float()
    pos_loss = -((1 - p) ** 2) * log_p * pos
    neg_loss = -((1 - target) ** 4) * (p ** 2) * log_1p * (1 - pos)
    n_pos = pos.sum().clamp(min=1.0)
    return ((pos_loss + neg_loss) * weight).sum() / n_pos


def wheel_loss(out: torch.Tensor, targets: BatchTargets) -> LossParts:
    heads = split_outputs(out)
    heat = focal_heatmap_loss(heads.heatmap_logit[:, 0], targets.heatmap.to(out.device),
                              targets.heatmap_weight.to(out.device))
    zero = out.sum() * 0.0
    if len(targets.batch_index) == 0:
        return LossParts(heat + zero, float(heat.detach()), 0.0, 0.0, 0.0, 0.0)
    b, y, x = (t.to(out.device) for t in (targets.batch_index, targets.cell_y, targets.cell_x))
    pick = lambda t: t[b, :, y, x]  # noqa: E731  (K, C)
    size = F.smooth_l1_loss(pick(heads.log_size), targets.log_size.to(out.device), beta=0.1)
    offset = F.l1_loss(pick(heads.offset), targets.offset.to(out.device))
    fm = targets.front_mask.to(out.device)
    front_all = F.binary_cross_entropy_with_logits(pick(heads.front_logit)[:, 0],
                                                   targets.front.to(out.device), reduction='none')
    front = (front_all * fm).sum() / fm.sum().clamp(min=1.0)
    gm = targets.group_mask.to(out.device)
    group_all = F.smooth_l1_loss(pick(heads.group), targets.group.to(out.device), beta=0.1,
                                 reduction='none').sum(dim=1)
    group = (group_all * gm).sum() / gm.sum().clamp(min=1.0)
    total = heat + 1.0 * size + 1.0 * offset + 0.5 * front + 0.5 * group
    return LossParts(total, float(heat.detach()), float(size.detach()), float(offset.detach()),
                     float(front.detach()), float(group.detach()))
