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
    from rclpy.executors import ExternalShutdownException

    from cyclist_state_ros.nodes.warning_echo import WarningEcho

    if args.duration < 0:
        raise ValueError(f'--duration must be >= 0, got {args.duration}')
    rclpy.init(args=['--ros-args', '-p', f'warnings_topic:={args.topic}'])
    node = None
    try:
        node = WarningEcho()
        print(f'listening on {args.topic} (Ctrl-C to stop)', flush=True)
        end = time.monotonic() + args.duration if args.duration else float('inf')
        while rclpy.ok() and time.monotonic() < end:
            rclpy.spin_once(node, timeout_sec=0.1)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0
