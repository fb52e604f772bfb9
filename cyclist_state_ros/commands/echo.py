"""`cyclist-state echo`: show collision warnings as a driver display would."""
from __future__ import annotations

import argparse


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument('--topic', default='/cyclist/collision_warnings',
                        help='CollisionWarningArray topic')
    parser.add_argument('--duration', type=float, default=0.0, metavar='S',
                        help='stop after S seconds (0: until Ctrl-C)')


def run(args: argparse.Namespace) -> int:
    import time

    import rclpy

    from cyclist_state_ros.nodes.common import node_session
    from cyclist_state_ros.nodes.warning_echo import WarningEcho

    if args.duration < 0:
        raise ValueError(f'--duration must be >= 0, got {args.duration}')
    with node_session(WarningEcho, ['--ros-args', '-p', f'warnings_topic:={args.topic}']) as node:
        print(f'listening on {args.topic} (Ctrl-C to stop)', flush=True)
        end = time.monotonic() + args.duration if args.duration else float('inf')
        while rclpy.ok() and time.monotonic() < end:
            rclpy.spin_once(node, timeout_sec=0.1)
    return 0
