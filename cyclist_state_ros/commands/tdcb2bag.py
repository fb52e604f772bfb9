"""`cyclist-state tdcb2bag`: one TDCB sequence (real or synthetic) -> rosbag2 folder (MCAP)."""
from __future__ import annotations

import argparse
from pathlib import Path


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument('--root', type=Path, required=True, help='TDCB root folder')
    parser.add_argument('--split', required=True, help='train, valid, test, NonVRU, ...')
    parser.add_argument('--sequence', required=True, help='sequence id, e.g. 2014-12-04_082614')
    parser.add_argument('--out', type=Path, required=True, help='output rosbag2 folder')
    parser.add_argument('--fps', type=float, default=10.0,
                        help='frame rate of the recording (TDCB files do not state it)')
    parser.add_argument('--scale', type=float, default=1.0,
                        help='resample images (and intrinsics, ground truth) by this factor')
    parser.add_argument('--overwrite', action='store_true', help='replace an existing bag')


def run(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from cyclist_state_ros.data.tdcb_bag import convert_sequence

    with tqdm(desc=f'tdcb2bag {args.sequence}', unit='frame', disable=None) as bar:
        def progress(done: int, total: int) -> None:
            bar.total = total
            bar.update(1)
        report = convert_sequence(args.root, args.split, args.sequence, args.out, args.fps,
                                  args.scale, args.overwrite, on_frame=progress)
    counts = ', '.join(f'{t} {n}' for t, n in sorted(report.messages.items()))
    state = 'interrupted; bag closed with' if report.interrupted else 'wrote'
    print(f'{state} {report.frames} frames to {report.bag}: {counts}')
    return 130 if report.interrupted else 0
