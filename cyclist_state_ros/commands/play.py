"""`cyclist-state play BAG`: publish a bag's topics with their original timing."""
from __future__ import annotations

import argparse
from pathlib import Path


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument('bag', type=Path, help='rosbag2 folder (MCAP) or .mcap file')
    parser.add_argument('--rate', type=float, default=1.0, help='playback speed factor (> 0)')
    parser.add_argument('--loop', action='store_true', help='play again from the start forever')
    parser.add_argument('--start', type=float, default=0.0, metavar='S',
                        help='skip the first S seconds of the bag')
    parser.add_argument('--topics', nargs='+', default=(), help='play only these topics')
    parser.add_argument('--wait-for', nargs='+', default=(), metavar='TOPIC',
                        help='wait until each of these topics has a subscriber before playing')


def run(args: argparse.Namespace) -> int:
    import rclpy
    from tqdm import tqdm

    from cyclist_state_ros.data.bag import BagReader
    from cyclist_state_ros.nodes.bag_player import BagPlayer, PlayOptions
    from cyclist_state_ros.nodes.common import node_session

    options = PlayOptions(rate=args.rate, loop=args.loop, start_s=args.start,
                          topics=tuple(args.topics), wait_for=tuple(args.wait_for))
    bag = BagReader(args.bag)
    if bag.truncated:
        print(f'warning: {args.bag} was not closed cleanly; playing its complete messages')
    with node_session(lambda: BagPlayer(bag, options)) as player:
        player.wait_for_subscribers(lambda t: rclpy.spin_once(player, timeout_sec=t))
        with tqdm(desc=f'play {args.bag.name}', unit='msg', disable=None) as bar:
            player.play(should_stop=lambda: not rclpy.ok(),
                        on_progress=lambda _t: bar.update(1))
        if rclpy.ok() and not player.wait_for_delivery():
            print(f'warning: not every subscriber acknowledged the last messages of {args.bag}')
        print(f'played {player.published} messages from {args.bag}')
    return 0
