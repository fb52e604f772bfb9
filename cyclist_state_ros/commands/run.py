"""`cyclist-state run`: the node graph on a bag (or live topics), warnings echoed as on a display."""
from __future__ import annotations

import argparse
from pathlib import Path

DEFAULT_BAG = 'crossing_collision'


def bags_dir() -> Path:
    return Path(__file__).resolve().parents[2] / 'bags'


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument('--bag', type=Path, default=None,
                        help=f'bag to play (default: bags/{DEFAULT_BAG}, a collision scenario)')
    parser.add_argument('--live', action='store_true',
                        help='no bag: run on live /camera topics until Ctrl-C')
    parser.add_argument('--rate', type=float, default=1.0, help='playback speed factor (> 0)')
    parser.add_argument('--record', type=Path, default=None, metavar='OUT',
                        help='record inputs and all /cyclist/* outputs to this MCAP bag')
    parser.add_argument('--params', type=Path, default=None, metavar='FILE',
                        help='extra ROS parameter YAML applied to every node')
    parser.add_argument('--log-dir', type=Path, default=None,
                        help='where node logs go (default: a temporary folder)')
    parser.add_argument('--debug-image', action='store_true',
                        help='also run debug_overlay: wheels, paths and warnings drawn on '
                             '/cyclist/debug_image (recorded with --record)')
    parser.add_argument('--video', type=Path, default=None, metavar='OUT.mp4',
                        help='write the debug overlay to this MP4 (implies --debug-image)')
    parser.add_argument('--ready-timeout', type=float, default=90.0,
                        help='seconds to wait for every node to connect')


def run(args: argparse.Namespace) -> int:
    from cyclist_state_ros.graph_run import GraphRun, RunOptions

    bag = None if args.live else (args.bag or bags_dir() / DEFAULT_BAG)
    if not args.live and args.bag is None and not bag.exists():
        raise FileNotFoundError(f'{bag}: the sample bags are not rendered yet: run `make run`, or '
                                'scripts/make_sample_bags.sh, or give --bag')
    options = RunOptions(bag=bag, rate=args.rate, record=args.record, params=args.params,
                         log_dir=args.log_dir, ready_timeout_s=args.ready_timeout,
                         debug_image=args.debug_image, video=args.video)
    return GraphRun(options).execute()
