"""`cyclist-state evaluate TARGET`: per-stage and end-to-end evaluation, JSON out."""
from __future__ import annotations

import argparse
import importlib

# target -> module with add_arguments(parser) and run(args)
TARGETS = {
    'ellipses': ('cyclist_state_ros.commands.evaluate_ellipses',
                 'ellipse fitting against gt_<image>.txt files (full image or VIA boxes)'),
    'wheels': ('cyclist_state_ros.commands.evaluate_wheels',
               'wheel detector (+ ellipse fitter) against VIA wheel labels'),
    'collision': ('cyclist_state_ros.commands.evaluate_collision',
                  'cyclist state and collision prediction on synthetic scenarios or bags'),
}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    sub = parser.add_subparsers(dest='target', required=True, metavar='TARGET')
    for name, (module, help_text) in TARGETS.items():
        p = sub.add_parser(name, help=help_text, description=help_text)
        p.set_defaults(_target_module=module)
        importlib.import_module(module).add_arguments(p)


def run(args: argparse.Namespace) -> int:
    return importlib.import_module(args._target_module).run(args)
