"""`cyclist-state bench`: image-stamp-to-warning latency, per-stage latency, throughput, CPU."""
from __future__ import annotations

import argparse
from pathlib import Path


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument('--rate', type=float, default=10.0, help='camera rate in Hz')
    parser.add_argument('--frames', type=int, default=100, help='frames to measure')
    parser.add_argument('--width', type=int, default=2048, help='image width (TDCB: 2048)')
    parser.add_argument('--height', type=int, default=1024, help='image height (TDCB: 1024)')
    parser.add_argument('--params', type=Path, default=None, metavar='FILE',
                        help='extra ROS parameter YAML applied to every node')
    parser.add_argument('--log-dir', type=Path, default=None, help='where node logs go')
    parser.add_argument('--json', type=Path, default=None, metavar='OUT', help='write results')


def run(args: argparse.Namespace) -> int:
    import json

    from tqdm import tqdm

    from cyclist_state_ros.bench import result_dict, run_bench

    with tqdm(total=args.frames, desc=f'bench {args.rate:g} Hz', unit='frame',
              disable=None) as bar:
        result = run_bench(args.rate, args.frames, args.width, args.height,
                           log_dir=args.log_dir, params=args.params, progress=bar.update)
    print(f'{result.frames} frames {result.width}x{result.height} at {result.rate_hz:g} Hz on '
          f'{result.machine}')
    print(f'  image stamp -> warning: median {result.latency_median_ms:.1f} ms, '
          f'p99 {result.latency_p99_ms:.1f} ms; dropped {result.dropped_frames}; '
          f'throughput {result.throughput_hz:.1f} Hz')
    for stage, ms in result.stages.items():
        print(f'  {stage:<10} median {ms:6.1f} ms  p99 {result.stages_p99[stage]:6.1f} ms')
    for node, cpu in result.cpu_percent.items():
        print(f'  cpu {node:<20} {cpu:5.1f} %')
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(result_dict(result), indent=2))
    return 0
