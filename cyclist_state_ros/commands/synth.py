"""`cyclist-state synth`: synthetic TDCB-layout dash-camera sequences with exact ground truth.

Writes, under --out ROOT, per sequence `synth-<scenario>-s<seed>`: leftImg8bit PNGs, labelData and
camera JSON per frame (TDCB layout), groundtruth/<split>/... JSON (wheel ellipses, cyclist states,
ego motion, collisions) and merges the wheels into via/<split>/via_region_data.json.
--sequences N renders seeds S, S+1, ... S+N-1 (with --scenario random a scenario per seed).
"""
from __future__ import annotations

import argparse
from pathlib import Path


def _yaw_rate(value: str) -> float | str:
    if value == 'random':
        return value
    try:
        return float(value)
    except ValueError:
        raise argparse.ArgumentTypeError(f'--ego-yaw-rate must be a number (rad/s) or "random", '
                                         f'got {value!r}') from None


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument('--scenario', default='random',
                        help='crossing_collision, crossing_clear, same_direction, oncoming, '
                             'turn_across, kerb_stop, multi or random (default: random)')
    parser.add_argument('--frames', type=int, default=60, help='frames per sequence (default 60)')
    parser.add_argument('--fps', type=float, default=10.0, help='frame rate (default 10)')
    parser.add_argument('--seed', type=int, default=0, help='seed of the first sequence')
    parser.add_argument('--sequences', type=int, default=1,
                        help='number of sequences, seeds seed..seed+N-1 (default 1)')
    parser.add_argument('--out', type=Path, required=True, help='dataset root to write into')
    parser.add_argument('--split', default='train', help='TDCB split folder (default train)')
    parser.add_argument('--width', type=int, default=2048, help='image width (default 2048)')
    parser.add_argument('--height', type=int, default=1024, help='image height (default 1024)')
    parser.add_argument('--backgrounds', type=Path, default=None,
                        help='folder of real road photos used as backdrops (never copied)')
    parser.add_argument('--ego-speed', type=float, default=None,
                        help='ego speed in m/s (default: random per scenario)')
    parser.add_argument('--ego-yaw-rate', type=_yaw_rate, default=0.0,
                        help='ego yaw rate in rad/s, or "random" (default 0: straight)')
    parser.add_argument('--via-min-visible', type=float, default=0.25,
                        help='write a VIA region for wheels at least this visible (default 0.25)')


def run(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from cyclist_state_ros.core.camera import tdcb_default_camera
    from cyclist_state_ros.data.synth.render import SequenceRenderer, load_backgrounds
    from cyclist_state_ros.data.synth.scenarios import SCENARIOS, sample_scene
    from cyclist_state_ros.data.synth.writer import sequence_id, write_sequence

    if args.scenario != 'random' and args.scenario not in SCENARIOS:
        raise ValueError(f'--scenario: unknown scenario {args.scenario!r} '
                         f'(known: {", ".join(SCENARIOS)}, random)')
    if args.frames < 1:
        raise ValueError(f'--frames must be >= 1, got {args.frames}')
    if not args.fps > 0:
        raise ValueError(f'--fps must be > 0, got {args.fps}')
    if args.sequences < 1:
        raise ValueError(f'--sequences must be >= 1, got {args.sequences}')
    if args.width < 64 or args.height < 32:
        raise ValueError(f'--width/--height must be at least 64x32, '
                         f'got {args.width}x{args.height}')
    if args.ego_speed is not None and not 0 < args.ego_speed <= 40:
        raise ValueError(f'--ego-speed must be in (0, 40] m/s, got {args.ego_speed}')
    if not 0 <= args.via_min_visible <= 1:
        raise ValueError(f'--via-min-visible must be in [0, 1], got {args.via_min_visible}')
    if not args.split or '/' in args.split:
        raise ValueError(f'--split must be a folder name, got {args.split!r}')
    backgrounds = load_backgrounds(args.backgrounds) if args.backgrounds else None
    camera = tdcb_default_camera(args.width, args.height)
    total = args.frames * args.sequences
    with tqdm(total=total, unit='frame', desc='synth') as bar:
        for seed in range(args.seed, args.seed + args.sequences):
            scene = sample_scene(args.scenario, seed, args.frames, args.fps, camera,
                                 ego_speed=args.ego_speed, ego_yaw_rate=args.ego_yaw_rate)
            bar.set_postfix_str(sequence_id(scene))
            renderer = SequenceRenderer(scene, camera, seed, backgrounds)
            truth = write_sequence(args.out, args.split, scene, camera, renderer,
                                   via_min_visible=args.via_min_visible,
                                   on_frame=lambda _i: bar.update(1))
            hits = [f'{c.trackid}@{c.time:.2f}s' for c in truth.collisions if c.collides]
            bar.write(f'{truth.sequence}: {len(scene.cyclists)} cyclist(s), ego '
                      f'{scene.ego_motion.speed:.1f} m/s, collision: {", ".join(hits) or "none"}')
    return 0
