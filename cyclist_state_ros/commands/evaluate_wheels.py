"""`cyclist-state evaluate wheels`: the wheel detector (+ ellipse fitter) against VIA wheel labels.

detection  precision / recall / F1 of boxes at IoU >= 0.5 (a label's box comes from any region
           shape: ellipse, circle, rect, polygon), one detection per label, greedy by score.
ellipse    the seed's metric: a labelled wheel counts when it is found AND the ellipse fitted in the
           detection's box overlaps the labelled ellipse >= 0.8 (filled-ellipse overlap ratio);
           precision over all fitted ellipses, recall over the labels that are ellipses/circles.
           Also the mean centre and semi-axis errors (px) of the fitted ellipses of found wheels.
ms_per_frame  median detector time per image (ellipse fitting reported separately).
Without --via every image in --images is taken to show no wheel (a false-positive count on
cyclist-free photos). With --synthetic ROOT the labels come from a synthetic root's ground truth
instead: wheels less visible than --min-visible or smaller than --min-height are ignore regions
(a detection on one is neither right nor wrong; missing one is no error), the protocol training
validates with.
"""
from __future__ import annotations

import argparse
from dataclasses import dataclass
from pathlib import Path



def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument('--images', type=Path, metavar='DIR',
                        help='folder the VIA file names its images relative to')
    parser.add_argument('--synthetic', type=Path, metavar='ROOT',
                        help='evaluate on a synthetic root (ground truth with visibility) '
                             'instead of --images/--via')
    parser.add_argument('--split', default=None,
                        help='with --synthetic: only this split (default: all splits)')
    parser.add_argument('--min-visible', type=float, default=0.5,
                        help='with --synthetic: less visible wheels are ignored (default 0.5)')
    parser.add_argument('--min-height', type=float, default=10.0,
                        help='with --synthetic: wheels shorter than this (px, at 2048 px frame '
                             'width) are ignored (default 10)')
    parser.add_argument('--via', type=Path, metavar='FILE',
                        help='via_region_data.json with the wheel labels (omit: no wheels '
                             'anywhere, count false positives)')
    parser.add_argument('--json', type=Path, metavar='OUT', help='write the results here')
    parser.add_argument('--overlay', type=Path, metavar='DIR',
                        help='write one PNG per image: labels green, found wheels blue, false '
                             'detections red, fitted ellipses yellow')
    parser.add_argument('--weights', type=Path, help='detector weights (default: packaged model)')
    parser.add_argument('--device', default='cpu', choices=('cpu', 'cuda'))
    parser.add_argument('--input-scale', type=float, default=None,
                        help='base-pass resize factor (default: the model config; 0 = auto)')
    parser.add_argument('--score-threshold', type=float, default=None)
    parser.add_argument('--max-detections', type=int, default=None)
    parser.add_argument('--no-band', action='store_true', help='skip the horizon-band pass')
    parser.add_argument('--no-ellipses', action='store_true', help='detector only')
    parser.add_argument('--iou', type=float, default=0.5, help='box match threshold')
    parser.add_argument('--overlap', type=float, default=0.8, help='ellipse match threshold')


@dataclass
class Truth:
    """One labelled wheel: its box, its ellipse when the label has one, ignore (not demanded)."""

    box: tuple[float, float, float, float]
    ellipse: object = None
    ignore: bool = False


def _load_items(args: argparse.Namespace) -> list[tuple[str, Path, list[Truth]]]:
    """(name, image path, truths) per image from --synthetic, or --images with/without --via."""
    if args.synthetic is not None:
        if args.images is not None or args.via is not None:
            raise ValueError('--synthetic replaces --images/--via; give one or the other')
        return _synthetic_items(args)
    if args.images is None:
        raise ValueError('give --images DIR (with --via FILE) or --synthetic ROOT')
    if not args.images.is_dir():
        raise FileNotFoundError(f'--images {args.images}: folder not found')
    from cyclist_state_ros.data.tdcb import list_images
    from cyclist_state_ros.data.via import read_via

    if args.via is not None:
        labels = {name: [Truth(r.box, r.ellipse) for r in regions]
                  for name, regions in read_via(args.via).items()}
    else:
        labels = {p.name: [] for p in list_images(args.images, '--images')}
    if not labels:
        raise ValueError(f'no images to evaluate ({args.via or args.images} lists none)')
    missing = [name for name in labels if not (args.images / name).is_file()]
    if missing:
        raise FileNotFoundError(f'{args.images}: {len(missing)} image(s) named in {args.via} not '
                                f'found, e.g. {missing[0]}')
    return [(name, args.images / name, truths) for name, truths in labels.items()]


def _synthetic_items(args: argparse.Namespace) -> list[tuple[str, Path, list[Truth]]]:
    from cyclist_state_ros.core.ellipse import ellipse_bounding_box
    from cyclist_state_ros.data.groundtruth import read_ground_truth
    from cyclist_state_ros.data.tdcb import tdcb_path

    root = args.synthetic
    pattern = f'{args.split or "*"}/tsinghuaDaimlerDataset/*_groundtruth.json'
    files = sorted((root / 'groundtruth').glob(pattern))
    if not files:
        raise FileNotFoundError(f'--synthetic {root}: no ground truth under '
                                f'{root / "groundtruth" / pattern}')
    items = []
    for gt_file in files:
        split = gt_file.parent.parent.name
        truth = read_ground_truth(gt_file)
        to_ref = 2048.0 / truth.image_width
        for frame in truth.frames:
            path = tdcb_path(root, 'leftImg8bit', split, truth.sequence, frame.frame)
            if not path.is_file():
                raise FileNotFoundError(f'{gt_file}: frame {frame.frame} image {path} missing')
            truths = []
            for w in frame.wheels:
                box = ellipse_bounding_box(w.ellipse)
                small = (box[3] - box[1]) * to_ref < args.min_height
                truths.append(Truth(box, w.ellipse,
                                    bool(w.visible_fraction < args.min_visible or small)))
            items.append((path.name, path, truths))
    return items


def _overlay(image, truths, dets, match, fits, path: Path) -> None:
    import cv2
    import numpy as np

    from cyclist_state_ros.core.ellipse import ellipse_points

    out = image.copy() if image.ndim == 3 else cv2.cvtColor(image, cv2.COLOR_GRAY2BGR)
    thick = max(1, round(out.shape[1] / 1000))
    for truth in truths:
        x0, y0, x1, y1 = (int(round(v)) for v in truth.box)
        cv2.rectangle(out, (x0, y0), (x1, y1), (0, 120, 0) if truth.ignore else (0, 200, 0), thick)
    matched = {d for d, _, _ in match.pairs}
    for i, d in enumerate(dets):
        color = (255, 128, 0) if i in matched else (0, 0, 255)
        cv2.rectangle(out, (int(d.x_min), int(d.y_min)), (int(d.x_max), int(d.y_max)), color,
                      thick)
        tag = {1: 'F', 2: 'R'}.get(d.wheel, '?') + f'{d.cyclist_index} {d.score:.2f}'
        cv2.putText(out, tag, (int(d.x_min), max(10, int(d.y_min) - 3)), cv2.FONT_HERSHEY_SIMPLEX,
                    0.4 * thick, color, thick)
    for fit in fits:
        if fit is not None:
            pts = ellipse_points(fit.ellipse, 64).round().astype(np.int32)
            cv2.polylines(out, [pts], True, (0, 255, 255), thick)
    path.parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(path), out)


def run(args: argparse.Namespace) -> int:
    import json
    import math
    import sys
    import time

    import cv2
    import numpy as np
    from tqdm import tqdm

    from cyclist_state_ros.core.wheel_detector import WheelDetector
    from cyclist_state_ros.core.wheel_metrics import PrecisionRecall, match_boxes

    if not 0.0 < args.iou <= 1.0 or not 0.0 < args.overlap <= 1.0:
        raise ValueError(f'--iou and --overlap must be in (0, 1], got {args.iou}, {args.overlap}')
    items = _load_items(args)
    overrides = dict(device=args.device, input_scale=args.input_scale,
                     score_threshold=args.score_threshold, max_detections=args.max_detections)
    if args.no_band:
        overrides['band_factor'] = 1.0
    detector = WheelDetector(args.weights, **overrides)
    fit_wheel_ellipse = ellipse_overlap = None
    if not args.no_ellipses:
        from cyclist_state_ros.core.ellipse_fit import fit_wheel_ellipse, to_gray
        from cyclist_state_ros.core.ellipse_metrics import ellipse_overlap

    detection = PrecisionRecall()
    n_fitted = n_ellipse_truths = n_ellipse_hits = 0
    center_err, major_err, minor_err = [], [], []
    det_ms, fit_ms, per_image = [], [], []
    n_gt = 0
    interrupted = False
    try:
        for name, path, truths in tqdm(items, desc='evaluate wheels', unit='img',
                                       file=sys.stderr):
            image = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
            if image is None:
                raise ValueError(f'{path}: not a readable image')
            if image.ndim == 3 and image.shape[2] == 4:
                image = cv2.cvtColor(image, cv2.COLOR_BGRA2BGR)
            encoding = 'mono8' if image.ndim == 2 else 'bgr8'
            t0 = time.perf_counter()
            dets = detector.detect(image, encoding)
            det_ms.append(1000 * (time.perf_counter() - t0))
            gt_boxes = np.array([r.box for r in truths], dtype=float).reshape(-1, 4)
            det_boxes = np.array([[d.x_min, d.y_min, d.x_max, d.y_max] for d in dets],
                                 dtype=float).reshape(-1, 4)
            ignore = np.array([t.ignore for t in truths], dtype=bool)
            match = match_boxes(det_boxes, np.array([d.score for d in dets]), gt_boxes, ignore,
                                iou_threshold=args.iou)
            detection.add(match.true_positives, match.false_positives, match.false_negatives)
            n_gt += int(np.count_nonzero(~ignore))
            # Detections on ignored wheels are neither counted as boxes nor as fitted ellipses.
            counted = {d for d, _, _ in match.pairs} | set(match.false_positive_indices)
            fits = []
            hits = 0
            if fit_wheel_ellipse is not None:
                t1 = time.perf_counter()
                gray = to_gray(image, encoding)
                fits = [fit_wheel_ellipse(gray, d) for d in dets]
                fit_ms.append(1000 * (time.perf_counter() - t1))
                n_fitted += sum(f is not None for i, f in enumerate(fits) if i in counted)
                n_ellipse_truths += sum(t.ellipse is not None and not t.ignore for t in truths)
                for d_i, g_i, _ in match.pairs:
                    truth, fit = truths[g_i].ellipse, fits[d_i]
                    if truth is None or fit is None:
                        continue
                    e = fit.ellipse
                    center_err.append(math.hypot(e.center_x - truth.center_x,
                                                 e.center_y - truth.center_y))
                    major_err.append(abs(e.semi_major - truth.semi_major))
                    minor_err.append(abs(e.semi_minor - truth.semi_minor))
                    if ellipse_overlap(e, truth) >= args.overlap:
                        hits += 1
                n_ellipse_hits += hits
            per_image.append({'image': name, 'n_gt': int(np.count_nonzero(~ignore)),
                              'n_ignored': int(np.count_nonzero(ignore)),
                              'n_detections': len(dets),
                              'true_positives': match.true_positives,
                              'false_positives': match.false_positives,
                              'false_negatives': match.false_negatives, 'ellipse_hits': hits,
                              'ms': round(det_ms[-1], 2)})
            if args.overlay is not None:
                _overlay(image, truths, dets, match, fits,
                         args.overlay / (Path(name).stem + '_wheels.png'))
    except KeyboardInterrupt:
        interrupted = True

    def prf(tp: int, n_pred: int, n_true: int) -> dict:
        p = tp / n_pred if n_pred else 1.0
        r = tp / n_true if n_true else 1.0
        return {'precision': p, 'recall': r, 'f1': 2 * p * r / (p + r) if p + r else 0.0,
                'true_positives': tp, 'predictions': n_pred, 'truths': n_true}

    mean = lambda v: float(np.mean(v)) if v else None  # noqa: E731
    result = {
        'detection': detection.to_dict(),
        'ellipse': (prf(n_ellipse_hits, n_fitted, n_ellipse_truths)
                    if fit_wheel_ellipse is not None else None),
        'ms_per_frame': float(np.median(det_ms)) if det_ms else None,
        'ellipse_fit_ms_per_frame': float(np.median(fit_ms)) if fit_ms else None,
        'n_images': len(per_image), 'n_gt': n_gt,
        'center_error_px': mean(center_err), 'semi_major_error_px': mean(major_err),
        'semi_minor_error_px': mean(minor_err),
        'iou_threshold': args.iou, 'overlap_threshold': args.overlap,
        'labels': (f'synthetic ground truth {args.synthetic} (ignored: visible < '
                   f'{args.min_visible} or height < {args.min_height} px at 2048 px width)'
                   if args.synthetic else str(args.via) if args.via else 'none (no wheels)'),
        'interrupted': interrupted, 'detector': detector.describe() | {'training': None},
        'per_image': per_image,
    }
    text = json.dumps(result, indent=2, default=str)
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(text + '\n')
    summary = {k: result[k] for k in ('detection', 'ellipse', 'ms_per_frame', 'n_images', 'n_gt',
                                      'center_error_px', 'semi_major_error_px',
                                      'semi_minor_error_px')}
    print(json.dumps(summary, indent=2))
    if interrupted:
        print('interrupted: partial results above', file=sys.stderr)
        return 130
    return 0
