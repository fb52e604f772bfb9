"""Ellipse detection side by side, in one run on the same inputs: this project's arc-based detector
against OpenCV's cv2.ximgproc.findEllipses (Jia et al. 2017) and cv2.ximgproc.EdgeDrawing
(EDCircles) ellipse detection.

Needs opencv-contrib-python-headless, which cannot share a venv with the project's
opencv-python-headless: run it through test/bench/ellipse_benchmark.sh, which makes
build/venv-bench from requirements-bench.txt and puts the project on PYTHONPATH.

Datasets:
- real: ../shared/data/ellipse_bench (images/ + gt/gt_<image>.txt), full-image mode for all three.
- synthetic wheel crops: a detector-like box (margin + jitter) around each exactly known tyre
  ellipse. Source `renderer`: sequences rendered by `cyclist-state synth` (ground truth through
  data/groundtruth.py); source `wheels`: core/ellipse_synth.py wheel images. Every detector gets
  the same crop (box + margin, resized as our box mode resizes it); its best-scored ellipse counts.
  Crops are also split by view: side-on (axis ratio >= 0.3) and edge-on (< 0.3), by axis-ratio
  band, by the renderer's visible_fraction and by the true semi-minor axis in px. Renderer
  wheels are evaluated when visible_fraction >= --min-visible (0.5), the tyre's bounds are >= 16
  px tall and its axis ratio >= --min-axis-ratio (0.1); the JSON records the selection.
Scores: precision / recall / F at overlap 0.8 (area of intersection / union of the filled
ellipses), ms per image or crop (median), as a table and optionally JSON.
"""
from __future__ import annotations

import argparse
import fnmatch
import json
import math
from pathlib import Path
import sys
import time

import cv2
import numpy as np
from tqdm import tqdm

from cyclist_state_ros.core.ellipse_fit import (EllipseFitParams, _to_ellipse, box_crop,
                                                detect_ellipses, fit_wheel_ellipse, to_gray)
from cyclist_state_ros.core.ellipse_metrics import (DEFAULT_OVERLAP, DetectionEvaluation,
                                                    DetectionScore, gt_file_name, read_gt_file)
from cyclist_state_ros.core.types import Ellipse

DEFAULT_REAL = Path(__file__).resolve().parents[2] / '..' / 'shared' / 'data' / 'ellipse_bench'
DETECTORS = ('ours', 'cv_findEllipses', 'cv_EdgeDrawing')


# Buckets: (name, low inclusive, high exclusive).
RATIO_BUCKETS = {'axis_ratio_0.0-0.1': (0.0, 0.1), 'axis_ratio_0.1-0.2': (0.1, 0.2),
                 'axis_ratio_0.2-0.3': (0.2, 0.3), 'axis_ratio_0.3-0.6': (0.3, 0.6),
                 'axis_ratio_0.6-1.0': (0.6, 1.01)}
VISIBLE_BUCKETS = {'visible_0.0-0.5': (0.0, 0.5), 'visible_0.5-0.8': (0.5, 0.8),
                   'visible_0.8-0.95': (0.8, 0.95), 'visible_0.95-1.0': (0.95, 1.01)}

# Semi-minor axis in image px: at overlap 0.8 a 2 px semi-minor axis must be right to ~0.3 px.
SEMI_MINOR_BUCKETS = {'semi_minor_0-3px': (0.0, 3.0), 'semi_minor_3-5px': (3.0, 5.0),
                      'semi_minor_5px+': (5.0, math.inf)}


def _bucket(buckets: dict[str, tuple[float, float]], value: float) -> str:
    for name, (low, high) in buckets.items():
        if low <= value < high:
            return name
    raise ValueError(f'{value} is in no bucket of {list(buckets)}')


def _require_contrib() -> None:
    if not hasattr(cv2, 'ximgproc'):
        sys.exit('cv2.ximgproc is missing: run this through test/bench/ellipse_benchmark.sh '
                 '(opencv-contrib-python-headless in build/venv-bench)')


def cv_find_ellipses(gray: np.ndarray) -> list[tuple[Ellipse, float]]:
    """cv2.ximgproc.findEllipses rows are (x, y, a, b, score, angle rad); checked on the real set
    (the header's 'radius, score' order is not what the binding returns)."""
    rows = cv2.ximgproc.findEllipses(gray)
    out = []
    if rows is not None:
        for x, y, a, b, score, angle in rows.reshape(-1, 6).astype(float):
            if a > 0 and b > 0:
                out.append((Ellipse(x, y, a, b, angle), score))
    return sorted(out, key=lambda item: -item[1])


def cv_edge_drawing(gray: np.ndarray) -> list[tuple[Ellipse, float]]:
    """EdgeDrawing.detectEllipses rows are (x, y, r, a, b, angle deg): r > 0 for circles; for
    ellipses a is along the angle (OpenCV's ed.py sample draws axes (r + a, r + b)). It gives no
    score: larger ellipses first, as the best per crop."""
    ed = cv2.ximgproc.createEdgeDrawing()
    ed.detectEdges(gray)
    rows = ed.detectEllipses()
    out = []
    if rows is not None:
        for x, y, r, a, b, angle in rows.reshape(-1, 6).astype(float):
            semi_1, semi_2 = (r, r) if r > 0 else (a, b)
            if semi_1 > 0 and semi_2 > 0:
                out.append((Ellipse(x, y, semi_1, semi_2, math.radians(angle)), semi_1 * semi_2))
    return sorted(out, key=lambda item: -item[1])


def ours_full(gray: np.ndarray) -> list[tuple[Ellipse, float]]:
    return [(d.ellipse, d.support) for d in detect_ellipses(gray)]


FULL = {'ours': ours_full, 'cv_findEllipses': cv_find_ellipses, 'cv_EdgeDrawing': cv_edge_drawing}


def bench_real(root: Path) -> dict:
    images = sorted(p for p in (root / 'images').iterdir() if p.is_file())
    if not images:
        raise SystemExit(f'{root / "images"}: no images')
    evaluations = {name: DetectionEvaluation() for name in DETECTORS}
    times: dict[str, list[float]] = {name: [] for name in DETECTORS}
    cpu: dict[str, list[float]] = {name: [] for name in DETECTORS}
    for path in tqdm(images, desc='ellipse_bench', unit='image'):
        image = cv2.imread(str(path), cv2.IMREAD_COLOR)
        if image is None:
            raise SystemExit(f'{path}: not a readable image')
        truths = read_gt_file(root / 'gt' / gt_file_name(path.name))
        gray = to_gray(image)
        for name in DETECTORS:
            start, start_cpu = time.perf_counter(), time.thread_time()
            found = FULL[name](gray)
            times[name].append(1000.0 * (time.perf_counter() - start))
            cpu[name].append(1000.0 * (time.thread_time() - start_cpu))
            evaluations[name].add_image([e for e, _ in found], truths)
    return {name: _summary(evaluations[name], times[name], cpu[name], 'ms_per_image')
            for name in DETECTORS}


def _summary(evaluation: DetectionEvaluation, times: list[float], cpu: list[float],
             time_key: str) -> dict:
    """Scores plus wall-clock and CPU (this thread) milliseconds; medians are the headline. CPU
    time is what the detector itself costs when other processes share the cores."""
    main = evaluation.main
    return {'precision': main.precision, 'recall': main.recall, 'f_measure': main.f_measure,
            'n_gt': main.n_gt, 'n_detected': main.n_detected,
            'n_true_positive': main.n_true_positive, time_key: float(np.median(times)),
            f'{time_key}_mean': float(np.mean(times)),
            f'cpu_{time_key}': float(np.median(cpu)), 'curve': evaluation.curve()}


def _synthetic_wheel_crops(source: str, count: int, seed: int, synth_root: Path | None,
                           min_visible: float = 0.5, min_axis_ratio: float = 0.1,
                           sequences: str = '*'):
    """Yields (image, box, true ellipse, visible fraction) for `count` wheels."""
    rng = np.random.default_rng(seed)
    if source == 'wheels':
        from cyclist_state_ros.core.ellipse_synth import render_wheel
        for _ in range(count):
            wheel = render_wheel(rng, size=int(rng.uniform(16, 160)))
            yield wheel.image, wheel.box, wheel.ellipse, 1.0
        return
    yield from _renderer_crops(rng, count, synth_root, min_visible, min_axis_ratio, sequences)


def _renderer_crops(rng: np.random.Generator, count: int, synth_root: Path | None,
                    min_visible: float = 0.5, min_axis_ratio: float = 0.1,
                    sequences: str = '*'):
    """Wheels of `cyclist-state synth` sequences (ground truth via data/groundtruth.py): boxes are
    the exact ellipse's bounds + 6 % margin + up to 8 % jitter per side, like a detector's.
    Skipped, as outside the issue's range: wheels less than `min_visible` visible (occlusion,
    image border), under 16 px tall, or more edge-on than `min_axis_ratio` (the axis ratio of
    the ground-truth outline; the renderer's tyres are tori, so an edge-on one is a band the
    tread's image width wide, a few px at most). The renderer's visible_fraction
    does not count the wheel's own rider, so rear wheels seen from behind may be mostly hidden.
    `sequences` (an fnmatch pattern on the sequence name, e.g. '*-s1??') picks a split, such as
    one synth seed's sequences for tuning and another's as held-out."""
    from cyclist_state_ros.core.ellipse import ellipse_bounding_box
    from cyclist_state_ros.data.groundtruth import read_ground_truth
    from cyclist_state_ros.data.tdcb import tdcb_path
    if synth_root is None or not (synth_root / 'groundtruth').is_dir():
        raise SystemExit('--synth-root DIR (output of `cyclist-state synth --out DIR`) is needed '
                         'for --synthetic renderer')
    produced = 0
    for truth_path in sorted((synth_root / 'groundtruth').rglob('*_groundtruth.json')):
        split = truth_path.parent.parent.name
        truth = read_ground_truth(truth_path)
        if not fnmatch.fnmatchcase(truth.sequence, sequences):
            continue
        for frame in truth.frames:
            image_path = tdcb_path(synth_root, 'leftImg8bit', split, truth.sequence, frame.frame)
            image = cv2.imread(str(image_path), cv2.IMREAD_COLOR)
            if image is None:
                raise SystemExit(f'{image_path}: missing or unreadable')
            for wheel in frame.wheels:
                x0, y0, x1, y1 = ellipse_bounding_box(wheel.ellipse)
                ratio = wheel.ellipse.semi_minor / wheel.ellipse.semi_major
                if wheel.visible_fraction < min_visible or y1 - y0 < 16 or ratio < min_axis_ratio:
                    continue
                bw, bh = x1 - x0, y1 - y0
                jit = rng.uniform(-0.08, 0.08, size=4) * np.array([bw, bh, bw, bh])
                box = (x0 - 0.06 * bw + jit[0], y0 - 0.06 * bh + jit[1],
                       x1 + 0.06 * bw + jit[2], y1 + 0.06 * bh + jit[3])
                yield image, box, wheel.ellipse, wheel.visible_fraction
                produced += 1
                if produced >= count:
                    return


def bench_synthetic(source: str, count: int, seed: int, synth_root: Path | None,
                    min_visible: float = 0.5, min_axis_ratio: float = 0.1,
                    sequences: str = '*') -> dict:
    params = EllipseFitParams()
    evaluations = {name: DetectionEvaluation() for name in DETECTORS}
    times: dict[str, list[float]] = {name: [] for name in DETECTORS}
    cpu: dict[str, list[float]] = {name: [] for name in DETECTORS}
    # Also split by view (side-on: axis ratio >= 0.3, edge-on: < 0.3), by finer axis-ratio
    # bands, by the renderer's visible_fraction (which misses the wheel's own rider) and by the
    # true semi-minor axis in px.
    buckets = {bucket: {name: DetectionEvaluation() for name in DETECTORS}
               for bucket in ('side_on', 'edge_on') + tuple(RATIO_BUCKETS) + tuple(VISIBLE_BUCKETS)
               + tuple(SEMI_MINOR_BUCKETS)}
    crops = _synthetic_wheel_crops(source, count, seed, synth_root, min_visible, min_axis_ratio,
                                   sequences)
    for image, box, truth, visible in tqdm(crops, total=count, desc=f'synthetic ({source})',
                                           unit='crop'):
        ratio = truth.semi_minor / truth.semi_major
        crop_buckets = ['side_on' if ratio >= 0.3 else 'edge_on',
                        _bucket(RATIO_BUCKETS, ratio), _bucket(VISIBLE_BUCKETS, visible),
                        _bucket(SEMI_MINOR_BUCKETS, truth.semi_minor)]
        gray = to_gray(image)
        start, start_cpu = time.perf_counter(), time.thread_time()
        fitted = fit_wheel_ellipse(gray, box, params)
        times['ours'].append(1000.0 * (time.perf_counter() - start))
        cpu['ours'].append(1000.0 * (time.thread_time() - start_cpu))
        evaluations['ours'].add_image([fitted.ellipse] if fitted else [], [truth])
        for bucket in crop_buckets:
            buckets[bucket]['ours'].add_image([fitted.ellipse] if fitted else [], [truth])
        # OpenCV's detectors see the very pixels our box mode fits on.
        work = box_crop(gray, box, params)
        for name in ('cv_findEllipses', 'cv_EdgeDrawing'):
            start, start_cpu = time.perf_counter(), time.thread_time()
            found = FULL[name](work.crop) if work is not None else []
            times[name].append(1000.0 * (time.perf_counter() - start))
            cpu[name].append(1000.0 * (time.thread_time() - start_cpu))
            best = []
            if found:
                e = found[0][0]
                # Back to the image's pixels as our fitter maps its own (ellipse_fit._to_ellipse).
                best = [_to_ellipse(np.array([e.center_x, e.center_y, e.semi_major, e.semi_minor,
                                              e.angle]), work.sx, work.sy, (work.x0, work.y0))]
            evaluations[name].add_image(best, [truth])
            for bucket in crop_buckets:
                buckets[bucket][name].add_image(best, [truth])
    out = {name: _summary(evaluations[name], times[name], cpu[name], 'ms_per_crop')
           for name in DETECTORS}
    for name in DETECTORS:
        out[name]['by_bucket'] = {bucket: buckets[bucket][name].main.as_dict()
                                  for bucket in buckets if buckets[bucket][name].main.n_gt}
        # Also the score without the wheels whose true semi-minor axis is < 3 px (at overlap
        # 0.8 it must be right to ~0.3 px: edge-on slivers of 1-2 px, most behind a leg).
        answerable = [buckets[b][name].main for b in SEMI_MINOR_BUCKETS if b != 'semi_minor_0-3px']
        total = DetectionScore(DEFAULT_OVERLAP, sum(a.n_true_positive for a in answerable),
                               sum(a.n_detected for a in answerable),
                               sum(a.n_gt for a in answerable))
        out[name]['semi_minor_3px_up'] = total.as_dict()
    return out


def _print_table(title: str, results: dict, time_key: str) -> None:
    print(f'\n{title}')
    print(f'{"detector":18s} {"P":>6s} {"R":>6s} {"F@0.8":>6s} {"n_gt":>5s} {"n_det":>6s} '
          f'{time_key + " median wall":>26s} {"cpu":>7s}')
    for name, r in results.items():
        print(f'{name:18s} {r["precision"]:6.3f} {r["recall"]:6.3f} {r["f_measure"]:6.3f} '
              f'{r["n_gt"]:5d} {r["n_detected"]:6d} {r[time_key]:26.2f} '
              f'{r["cpu_" + time_key]:7.2f}')


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--real', default=str(DEFAULT_REAL.resolve()),
                        help='ellipse_bench folder with images/ and gt/ (default: shared data); '
                             '"none" skips it')
    parser.add_argument('--synthetic', choices=('wheels', 'renderer', 'none'), default='wheels')
    parser.add_argument('--synth-root', type=Path, default=None,
                        help='output folder of `cyclist-state synth` (for --synthetic renderer)')
    parser.add_argument('--crops', type=int, default=300, help='synthetic wheel crops')
    parser.add_argument('--seed', type=int, default=0)
    parser.add_argument('--min-visible', type=float, default=0.5,
                        help='renderer crops: least visible_fraction of a wheel to evaluate it')
    parser.add_argument('--min-axis-ratio', type=float, default=0.1,
                        help='renderer crops: least semi-minor / semi-major to evaluate a wheel')
    parser.add_argument('--sequences', default='*',
                        help="renderer crops: only sequences whose name matches this fnmatch "
                             "pattern (e.g. '*-s1??' for one synth seed's sequences)")
    parser.add_argument('--json', type=Path, default=None, help='write all numbers here')
    args = parser.parse_args(argv)
    _require_contrib()
    cv2.setNumThreads(1)
    report = {'opencv': cv2.__version__}
    if args.real != 'none':
        args.real = Path(args.real)
        if not (args.real / 'images').is_dir():
            raise SystemExit(f'{args.real}: no images/ folder')
        report['real'] = bench_real(args.real)
        _print_table(f'real: {args.real} (full image)', report['real'], 'ms_per_image')
    if args.synthetic != 'none':
        report['synthetic'] = bench_synthetic(args.synthetic, args.crops, args.seed,
                                              args.synth_root, args.min_visible,
                                              args.min_axis_ratio, args.sequences)
        report['synthetic_selection'] = {'min_visible': args.min_visible,
                                         'sequences': args.sequences,
                                         'min_axis_ratio': args.min_axis_ratio,
                                         'min_height_px': 16}
        report['synthetic_source'] = args.synthetic
        _print_table(f'synthetic wheel crops ({args.synthetic}, {args.crops}, seed {args.seed})',
                     report['synthetic'], 'ms_per_crop')
        for name, r in report['synthetic'].items():
            a = r['semi_minor_3px_up']
            print(f'  {name}: F without semi-minor < 3 px {a["f_measure"]:.3f} '
                  f'({a["n_gt"]} crops)')
            for bucket, v in r['by_bucket'].items():
                print(f'    {bucket:24s} F {v["f_measure"]:.3f} (P {v["precision"]:.3f} '
                      f'R {v["recall"]:.3f}, {v["n_gt"]} crops)')
    if 'real' in report:
        ours = report['real']['ours']['f_measure']
        others = max(report['real'][n]['f_measure'] for n in DETECTORS[1:])
        print(f'\nreal set: ours F {ours:.3f} vs best OpenCV F {others:.3f} '
              f'({ours - others:+.3f})')
    if args.json:
        args.json.write_text(json.dumps(report, indent=2))
    return 0


if __name__ == '__main__':
    try:
        sys.exit(main())
    except KeyboardInterrupt:
        print('interrupted', file=sys.stderr)
        sys.exit(130)
