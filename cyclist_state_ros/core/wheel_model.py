"""WheelNet: a compact anchor-free (CenterNet-style) wheel detector trained from scratch.

The network sees a downscaled frame and predicts, on a grid at stride 4:
  heatmap  (1)  wheel-centre likelihood (logit), one peak per wheel
  front    (1)  logit of "this wheel is the front wheel" (0.5 where the view cannot tell)
  size     (2)  log of the box width and height in grid cells
  offset   (2)  sub-cell position of the centre, in cells
  group    (2)  vector from the wheel centre to its cyclist's centre (midpoint of the two wheel
                centres), in units of the wheel box's larger side; wheels whose vectors meet belong
                to one cyclist

Depthwise-separable convolutions keep it cheap on a CPU; a small top-down pyramid brings the context
of stride 16-32 (rider, frame, handlebar: needed for front/rear and grouping) down to stride 4.
Pure torch: no ROS, no torchvision.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass, field
import math

import torch
from torch import nn
import torch.nn.functional as F

STRIDE = 4
# Output channel layout of the head.
OUT_HEATMAP = slice(0, 1)
OUT_FRONT = slice(1, 2)
OUT_SIZE = slice(2, 4)
OUT_OFFSET = slice(4, 6)
OUT_GROUP = slice(6, 8)
NUM_OUTPUTS = 8
# Focal-loss prior (CenterNet): start with every cell at p = 0.1 so early training is stable.
HEATMAP_PRIOR_BIAS = -math.log((1 - 0.1) / 0.1)


@dataclass
class WheelNetConfig:
    """Widths of the backbone stages (strides 2, 4, 8, 16, 32) and of the pyramid/head."""

    stem_channels: int = 16
    stage_channels: tuple[int, int, int, int] = (24, 48, 96, 128)
    stage_blocks: tuple[int, int, int, int] = (1, 2, 3, 2)
    pyramid_channels: int = 48
    head_channels: int = 48

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict) -> 'WheelNetConfig':
        try:
            return cls(stem_channels=int(data['stem_channels']),
                       stage_channels=tuple(int(c) for c in data['stage_channels']),
                       stage_blocks=tuple(int(b) for b in data['stage_blocks']),
                       pyramid_channels=int(data['pyramid_channels']),
                       head_channels=int(data['head_channels']))
        except (KeyError, TypeError, ValueError) as exc:
            raise ValueError(f'malformed WheelNet architecture config ({exc})') from None


class SeparableConv(nn.Module):
    """Depthwise kxk (optionally strided) + BN + ReLU, then pointwise 1x1 + BN + ReLU."""

    def __init__(self, in_ch: int, out_ch: int, stride: int = 1, kernel: int = 3) -> None:
        super().__init__()
        self.depthwise = nn.Conv2d(in_ch, in_ch, kernel, stride, kernel // 2, groups=in_ch,
                                   bias=False)
        self.bn1 = nn.BatchNorm2d(in_ch)
        self.pointwise = nn.Conv2d(in_ch, out_ch, 1, bias=False)
        self.bn2 = nn.BatchNorm2d(out_ch)
        self.residual = stride == 1 and in_ch == out_ch

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        y = F.relu(self.bn1(self.depthwise(x)), inplace=True)
        y = self.bn2(self.pointwise(y))
        if self.residual:
            y = y + x
        return F.relu(y, inplace=True)


def _stage(in_ch: int, out_ch: int, blocks: int, kernel: int) -> nn.Sequential:
    layers = [SeparableConv(in_ch, out_ch, stride=2, kernel=kernel)]
    layers += [SeparableConv(out_ch, out_ch, kernel=kernel) for _ in range(blocks - 1)]
    return nn.Sequential(*layers)


class WheelNet(nn.Module):
    """Backbone (stride 32) + top-down pyramid to stride 4 + one shared prediction head."""

    def __init__(self, config: WheelNetConfig | None = None) -> None:
        super().__init__()
        self.config = config or WheelNetConfig()
        c = self.config
        self.stem = nn.Sequential(nn.Conv2d(3, c.stem_channels, 3, 2, 1, bias=False),
                                  nn.BatchNorm2d(c.stem_channels), nn.ReLU(inplace=True))
        chans = (c.stem_channels,) + tuple(c.stage_channels)
        # 5x5 depthwise in the deep stages: a large receptive field (whole bicycle) for little cost.
        kernels = (3, 3, 5, 5)
        self.stages = nn.ModuleList(_stage(chans[i], chans[i + 1], c.stage_blocks[i], kernels[i])
                                    for i in range(4))
        p = c.pyramid_channels
        self.laterals = nn.ModuleList(nn.Conv2d(ch, p, 1) for ch in c.stage_channels)
        self.smooth = nn.ModuleList(SeparableConv(p, p) for _ in range(3))
        self.head = nn.Sequential(SeparableConv(p, c.head_channels),
                                  nn.Conv2d(c.head_channels, NUM_OUTPUTS, 1))
        nn.init.constant_(self.head[-1].bias, 0.0)
        with torch.no_grad():
            self.head[-1].bias[OUT_HEATMAP] = HEATMAP_PRIOR_BIAS

    @staticmethod
    def input_multiple() -> int:
        """Input height and width must be multiples of this (the backbone's total stride)."""
        return 32

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """x: (B, 3, H, W) float RGB in [0, 1] with H, W multiples of 32 -> (B, 8, H/4, W/4)."""
        x = self.stem(x)
        features = []
        for stage in self.stages:
            x = stage(x)
            features.append(x)
        # Top-down: stride 32 -> 16 -> 8 -> 4, adding each lateral.
        y = self.laterals[3](features[3])
        for level in (2, 1, 0):
            y = F.interpolate(y, size=features[level].shape[-2:], mode='nearest')
            y = self.smooth[level](y + self.laterals[level](features[level]))
        return self.head(y)


def count_parameters(model: nn.Module) -> int:
    return sum(p.numel() for p in model.parameters())


@dataclass
class HeadOutputs:
    """The head's channels split by meaning (all (B, k, h, w))."""

    heatmap_logit: torch.Tensor
    front_logit: torch.Tensor
    log_size: torch.Tensor
    offset: torch.Tensor
    group: torch.Tensor
    extra: dict = field(default_factory=dict)


def split_outputs(out: torch.Tensor) -> HeadOutputs:
    if out.dim() != 4 or out.shape[1] != NUM_OUTPUTS:
        raise ValueError(f'expected head output (B, {NUM_OUTPUTS}, h, w), got {tuple(out.shape)}')
    return HeadOutputs(heatmap_logit=out[:, OUT_HEATMAP], front_logit=out[:, OUT_FRONT],
                       log_size=out[:, OUT_SIZE], offset=out[:, OUT_OFFSET],
                       group=out[:, OUT_GROUP])
