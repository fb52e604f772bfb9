"""The `cyclist-state` command: one subcommand per module, each registering its own arguments.

Modules are imported only when their subcommand runs, so `cyclist-state echo` never loads torch.
"""
from __future__ import annotations

import argparse
import importlib
import signal
import sys

# subcommand -> (module, one-line help). Each module has add_arguments(parser) and run(args) -> int.
COMMANDS: dict[str, tuple[str, str]] = {
    'run': ('cyclist_state_ros.commands.run', 'run the node graph on a bag, echoing warnings'),
    'tdcb2bag': ('cyclist_state_ros.commands.tdcb2bag', 'pack a TDCB sequence into an MCAP bag'),
    'play': ('cyclist_state_ros.commands.play', 'publish a bag with its original timing'),
    'synth': ('cyclist_state_ros.commands.synth', 'synthetic TDCB-layout sequences with ground truth'),
    'echo': ('cyclist_state_ros.commands.echo', 'show collision warnings as a driver display'),
    'bench': ('cyclist_state_ros.commands.bench', 'latency and throughput of the graph'),
    'evaluate': ('cyclist_state_ros.commands.evaluate', 'evaluate a stage or the whole graph'),
    'train': ('cyclist_state_ros.commands.train', 'train the wheel detector (synthetic + VIA data)'),
}


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog='cyclist-state', description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest='command', required=True, metavar='COMMAND')
    for name, (module, help_text) in COMMANDS.items():
        p = sub.add_parser(name, help=help_text, description=help_text)
        p.set_defaults(_module=module)
        importlib.import_module(module).add_arguments(p)
    return parser


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    args = build_parser().parse_args(argv)
    # SIGTERM ends a run like Ctrl-C, so files being written are closed properly.
    signal.signal(signal.SIGTERM, signal.default_int_handler)
    try:
        return int(importlib.import_module(args._module).run(args) or 0)
    except KeyboardInterrupt:
        print('interrupted', file=sys.stderr)
        return 130
    except (FileNotFoundError, ValueError) as exc:
        # Bad input: the message names the input, no traceback for users.
        print(f'cyclist-state {args.command}: error: {exc}', file=sys.stderr)
        return 2


if __name__ == '__main__':
    sys.exit(main())
