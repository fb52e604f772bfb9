"""What a driver display shows of the collision warnings: one line per change of level per cyclist."""
from __future__ import annotations

from dataclasses import dataclass, field
import math
from typing import Sequence

from cyclist_state_ros.core.types import LEVEL_NAMES, LEVEL_NONE, CollisionWarning


def format_warning(stamp_s: float, warning: CollisionWarning) -> str:
    ttc = (f'TTC {warning.time_to_collision:4.1f} s' if math.isfinite(warning.time_to_collision)
           else 'TTC   -  ')
    dist = f'{warning.distance:5.1f} m' if math.isfinite(warning.distance) else '    - m'
    return (f'[{stamp_s:10.3f}] {warning.cyclist_id:<12} {LEVEL_NAMES[warning.level]:<8} '
            f'{ttc}  distance {dist}  p={warning.probability:.2f}')


@dataclass
class WarningDisplay:
    """Remembers each cyclist's last level; reports only changes, and cyclists that disappear."""

    levels: dict[str, int] = field(default_factory=dict)
    max_level_seen: int = LEVEL_NONE

    def update(self, stamp_s: float, warnings: Sequence[CollisionWarning]) -> list[str]:
        lines = []
        present = set()
        for w in warnings:
            present.add(w.cyclist_id)
            self.max_level_seen = max(self.max_level_seen, w.level)
            if self.levels.get(w.cyclist_id, LEVEL_NONE) != w.level:
                lines.append(format_warning(stamp_s, w))
            self.levels[w.cyclist_id] = w.level
        for gone in [c for c in self.levels if c not in present]:
            if self.levels[gone] != LEVEL_NONE:
                lines.append(f'[{stamp_s:10.3f}] {gone:<12} {"CLEARED":<8} (track lost)')
            del self.levels[gone]
        return lines
