"""`cyclist-state train`: train the wheel detector on synthetic sequences and/or VIA-labelled images.

Writes {out}/wheel_detector.pt + wheel_detector.json (load with the node's `weights` parameter or
copy both into cyclist_state_ros/models/ to ship them) and {out}/checkpoint.pt for --resume.
Ctrl-C stops cleanly: the checkpoint and the model trained so far are written first.
"""
from __future__ import annotations

import argparse
from pathlib import Path


def _positive_int(text: str) -> int:
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f'must be >= 1, got {value}')
    return value


def _crop(text: str) -> tuple[int, int]:
    try:
        w, h = (int(v) for v in text.lower().split('x'))
    except ValueError:
        raise argparse.ArgumentTypeError(f'crop must look like 384x192, got {text!r}') from None
    if w % 32 or h % 32 or w < 64 or h < 64:
        raise argparse.ArgumentTypeError(f'crop sides must be multiples of 32 and >= 64, got {text}')
    return w, h


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument('--data', nargs='+', required=True, type=Path, metavar='ROOT',
                        help='synthetic roots (groundtruth/), TDCB roots with via/*/'
                             'via_region_data.json, VIA files or folders holding one')
    parser.add_argument('--out', required=True, type=Path, metavar='DIR',
                        help='output folder for weights, config JSON and checkpoint')
    parser.add_argument('--steps', type=_positive_int, default=6000,
                        help='optimisation steps in total (a resumed run continues to this count)')
    parser.add_argument('--batch', type=_positive_int, default=16, help='crops per step')
    parser.add_argument('--crop', type=_crop, default=(384, 192), metavar='WxH',
                        help='training crop size in model-input pixels')
    parser.add_argument('--scale-range', type=float, nargs=2, default=(0.3, 0.85),
                        metavar=('LO', 'HI'),
                        help='training crop scales: model-input px per px of a 2048 px wide frame')
    parser.add_argument('--base-scale', type=float, default=0.5,
                        help='the base pass scale the trained model is configured to run at '
                             '(2048 px frame -> base-scale x 2048 px model input)')
    parser.add_argument('--band-factor', type=float, default=1.5,
                        help='horizon-band pass scale / base scale in the written config (<= 1: '
                             'no band pass)')
    parser.add_argument('--thin-focus', type=float, default=0.0, metavar='W',
                        help='extra weight (>= 0) for near-edge-on wheels when a crop is centred '
                             'on a wheel (0: every wheel alike)')
    parser.add_argument('--lr', type=float, default=3e-3, help='peak learning rate (AdamW)')
    parser.add_argument('--seed', type=int, default=0)
    parser.add_argument('--val-fraction', type=float, default=0.1,
                        help='fraction of sequences (real images: of images) held out')
    parser.add_argument('--threads', type=_positive_int, default=1,
                        help='torch CPU threads (1 leaves the machine usable for others)')
    parser.add_argument('--checkpoint-every', type=_positive_int, default=500, metavar='STEPS')
    parser.add_argument('--resume', type=Path, metavar='CKPT',
                        help='continue from a checkpoint.pt written by an earlier run')
    parser.add_argument('--no-progress', action='store_true', help='no progress bar')


def run(args: argparse.Namespace) -> int:
    import json
    import sys

    from cyclist_state_ros.training.wheel_data import (AugmentSettings, read_training_source,
                                                       split_by_group)
    from cyclist_state_ros.training.wheel_trainer import TrainRun, TrainSettings, run_training

    images = []
    for source in args.data:
        images += read_training_source(source)
    train_images, val_images = split_by_group(images, args.val_fraction, args.seed)
    if not train_images:
        raise ValueError(f'--val-fraction {args.val_fraction} leaves no training images')
    lo, hi = args.scale_range
    if not 0.02 <= lo < hi <= 4.0:
        raise ValueError(f'--scale-range must satisfy 0.02 <= LO < HI <= 4, got {lo} {hi}')
    if not lo <= args.base_scale <= hi:
        raise ValueError(f'--base-scale {args.base_scale} lies outside --scale-range {lo} {hi}')
    if not 0.0 <= args.thin_focus <= 100.0:
        raise ValueError(f'--thin-focus must lie in [0, 100], got {args.thin_focus}')
    settings = TrainSettings(steps=args.steps, batch=args.batch, lr=args.lr, seed=args.seed,
                             threads=args.threads, checkpoint_every=args.checkpoint_every,
                             inference_sigma=args.base_scale, band_factor=args.band_factor,
                             augment=AugmentSettings(crop_width=args.crop[0],
                                                     crop_height=args.crop[1],
                                                     sigma_min=lo, sigma_max=hi,
                                                     thin_focus=args.thin_focus))
    n_wheels = sum(im.n_wheels for im in images)
    print(f'training on {len(train_images)} images, validating on {len(val_images)} '
          f'({n_wheels} labelled wheels in all); output {args.out}', file=sys.stderr)
    run_ = TrainRun(train_images=train_images, val_images=val_images,
                    sources=[str(p) for p in args.data], out_dir=args.out, settings=settings,
                    resume=args.resume, command=' '.join(['cyclist-state'] + sys.argv[1:]),
                    val_fraction=args.val_fraction)
    try:
        record = run_training(run_, progress=not args.no_progress)
    except KeyboardInterrupt:
        print(f'interrupted: checkpoint and partial model written to {args.out}; continue with '
              f'--resume {args.out / "checkpoint.pt"}', file=sys.stderr)
        return 130
    summary = {'weights': str(args.out / 'wheel_detector.pt'), 'steps': record['steps_done'],
               'train_time_s': record['train_time_s'], 'validation': record['validation']}
    print(json.dumps(summary, indent=2))
    return 0
