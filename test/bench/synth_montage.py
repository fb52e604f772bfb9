"""Montage of synthetic frames of every scenario with ground truth overlaid, and render rates.

  .venv/bin/python test/bench/synth_montage.py [--out docs/synth_montage.png] [--seed 1]
      [--backgrounds ../shared/data/backgrounds] [--rate]

Rows: scenarios; columns: frames at 30 % and 60 % of a 60-frame, 10 fps sequence, then 80 % or,
in rows with a collision, the last frame before the first contact. Overlay: front wheel ellipses
green, rear magenta (thin when less than half visible), cyclist boxes orange. --rate also times
rendering (without disk writes) at 2048x1024 and 1024x512 and prints frames/s.
"""
from __future__ import annotations

import argparse
from pathlib import Path
import sys
import time

import cv2
import numpy as np

from cyclist_state_ros.core.camera import tdcb_default_camera
from cyclist_state_ros.data.synth.render import (SequenceRenderer, draw_ground_truth,
                                                 load_backgrounds)
from cyclist_state_ros.data.synth.scenarios import SCENARIOS, sample_scene

REPO = Path(__file__).resolve().parents[2]


def montage(seed: int, backgrounds: list[Path] | None, tile_w: int = 384) -> np.ndarray:
    cam = tdcb_default_camera(1024, 512)
    frames, fps = 60, 10.0
    rows = []
    for r, scenario in enumerate(SCENARIOS):
        scene = sample_scene(scenario, seed + r, frames, fps, cam)
        # Real photo backdrops on every other row when given, procedural otherwise.
        use_bg = backgrounds if (backgrounds and r % 2 == 1) else None
        renderer = SequenceRenderer(scene, cam, seed + r, use_bg)
        tiles = []
        hits = [c.collision_time for c in scene.cyclists if c.collision_time is not None]
        # Collision rows: the last column is the last frame before the first contact.
        last = int(min(hits) * fps) if hits else int(0.8 * (frames - 1))
        for i in (int(0.3 * (frames - 1)), int(0.6 * (frames - 1)), last):
            rendered = renderer.render(i)
            over = draw_ground_truth(rendered.image, rendered)
            tile = cv2.resize(over, (tile_w, tile_w // 2), interpolation=cv2.INTER_AREA)
            text = f'{scenario}  t={i / fps:.1f}s'
            if hits:
                text += f'  contact {min(hits):.2f}s'
            cv2.rectangle(tile, (0, 0), (tile_w, 16), (0, 0, 0), -1)
            cv2.putText(tile, text, (4, 12), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (255, 255, 255), 1,
                        cv2.LINE_AA)
            tiles.append(tile)
        rows.append(np.hstack(tiles))
    return np.vstack(rows)


def save_small_png(image: np.ndarray, path: Path) -> int:
    """Write a palette PNG (256 colours) to keep the montage small; returns its size in bytes."""
    from PIL import Image
    path.parent.mkdir(parents=True, exist_ok=True)
    pil = Image.fromarray(cv2.cvtColor(image, cv2.COLOR_BGR2RGB))
    pil.quantize(colors=256, method=Image.Quantize.MEDIANCUT).save(path, optimize=True)
    return path.stat().st_size


def render_rate(width: int, height: int, frames: int = 20, seed: int = 3) -> float:
    cam = tdcb_default_camera(width, height)
    scene = sample_scene('multi', seed, frames, 10.0, cam)
    renderer = SequenceRenderer(scene, cam, seed)
    t0 = time.perf_counter()
    for i in range(frames):
        renderer.render(i)
    return frames / (time.perf_counter() - t0)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--out', type=Path, default=REPO / 'docs' / 'synth_montage.png')
    parser.add_argument('--seed', type=int, default=1)
    parser.add_argument('--backgrounds', type=Path, default=None)
    parser.add_argument('--rate', action='store_true', help='also print render frames/s')
    args = parser.parse_args()
    backgrounds = load_backgrounds(args.backgrounds) if args.backgrounds else None
    image = montage(args.seed, backgrounds)
    size = save_small_png(image, args.out)
    print(f'{args.out}: {image.shape[1]}x{image.shape[0]}, {size / 1e6:.2f} MB')
    if args.rate:
        for w, h in ((2048, 1024), (1024, 512)):
            print(f'render {w}x{h}: {render_rate(w, h):.1f} frames/s (one core, no disk writes)')
    return 0


if __name__ == '__main__':
    sys.exit(main())
