"""`cyclist-state evaluate ellipses`: the arc-based ellipse fitter against gt_<image>.txt files.

Full-image mode detects every ellipse of each image; box mode (--boxes VIA.json) fits one ellipse
inside each labelled region's box, as the ellipse_fitter node does with detector boxes. Matching is
the standard protocol: overlap ratio (intersection / union of the filled ellipses) >= --overlap,
one to one, greedily by overlap; precision, recall, F at that threshold and along 0.5-0.95.
"""
from __future__ import annotations

import argparse
from pathlib import Path



def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument('--images', type=Path, required=True, help='folder of images')
    parser.add_argument('--gt', type=Path, required=True,
                        help='folder of gt_<image name>.txt files (N, then N lines '
                             'xc yc a b theta)')
    parser.add_argument('--boxes', type=Path, default=None,
                        help='VIA region JSON: fit one ellipse per labelled region box (box mode)')
    parser.add_argument('--overlap', type=float, default=0.8,
                        help='overlap ratio for a match (default 0.8)')
    parser.add_argument('--json', type=Path, default=None, help='write the results here')
    parser.add_argument('--overlay', type=Path, default=None,
                        help='write each image with truth (green) and detections (red) here')
    parser.add_argument('--plot', type=Path, default=None, metavar='OUT.png',
                        help='plot precision, recall and F-measure over the overlap threshold')


def run(args: argparse.Namespace) -> int:
    import json
    import time

    import cv2
    import numpy as np
    from tqdm import tqdm

    from cyclist_state_ros.core.ellipse_fit import (EllipseFitParams, detect_ellipses,
                                                    fit_wheel_ellipse, to_gray)
    from cyclist_state_ros.core.ellipse_metrics import (DetectionEvaluation, gt_file_name,
                                                        read_gt_file)
    from cyclist_state_ros.core.overlay import draw_ellipse

    if not 0.0 < args.overlap <= 1.0:
        raise ValueError(f'--overlap {args.overlap} must be in (0, 1]')
    if args.plot is not None:
        from cyclist_state_ros.plots import check_plot_path
        check_plot_path(args.plot)
    from cyclist_state_ros.data.tdcb import list_images

    images = list_images(args.images, '--images')
    if not args.gt.is_dir():
        raise FileNotFoundError(f'--gt {args.gt}: not a folder')
    boxes_by_image = None
    if args.boxes is not None:
        from cyclist_state_ros.data.via import read_via
        if not args.boxes.is_file():
            raise FileNotFoundError(f'--boxes {args.boxes}: no such file')
        boxes_by_image = {Path(name).name: regions
                          for name, regions in read_via(args.boxes).items()}
    if args.overlay is not None:
        args.overlay.mkdir(parents=True, exist_ok=True)

    box_params = EllipseFitParams()
    evaluation = DetectionEvaluation(threshold=args.overlap)
    image_ms: list[float] = []
    box_ms: list[float] = []
    per_image = []
    for path in tqdm(images, desc='evaluate ellipses', unit='image'):
        gt_path = args.gt / gt_file_name(path.name)
        if not gt_path.is_file():
            raise FileNotFoundError(f'{gt_path}: no ground truth for image {path}')
        truths = read_gt_file(gt_path)
        image = cv2.imread(str(path), cv2.IMREAD_COLOR)
        if image is None:
            raise ValueError(f'{path}: not a readable image')
        start = time.perf_counter()
        gray = to_gray(image)
        if boxes_by_image is None:
            found = [d.ellipse for d in detect_ellipses(gray)]
            n_boxes = 0
        else:
            regions = boxes_by_image.get(path.name, [])
            found = []
            for region in regions:
                box_start = time.perf_counter()
                fitted = fit_wheel_ellipse(gray, region.box, box_params)
                box_ms.append(1000.0 * (time.perf_counter() - box_start))
                if fitted is not None:
                    found.append(fitted.ellipse)
            n_boxes = len(regions)
        image_ms.append(1000.0 * (time.perf_counter() - start))
        matches = evaluation.add_image(found, truths)
        per_image.append({'image': path.name, 'n_gt': len(truths), 'n_detected': len(found),
                          'n_true_positive': len(matches), 'n_boxes': n_boxes,
                          'overlaps': [round(o, 4) for _, _, o in matches]})
        if args.overlay is not None:
            canvas = image.copy()
            for color, ellipses in (((0, 255, 0), truths), ((0, 0, 255), found)):
                for e in ellipses:
                    draw_ellipse(canvas, e, color)
            cv2.imwrite(str(args.overlay / (path.stem + '_ellipses.png')), canvas)

    main = evaluation.main
    result = {'mode': 'boxes' if boxes_by_image is not None else 'full_image',
              'overlap': args.overlap, 'precision': main.precision, 'recall': main.recall,
              'f_measure': main.f_measure, 'n_gt': main.n_gt, 'n_detected': main.n_detected,
              'n_true_positive': main.n_true_positive, 'n_images': len(images),
              'ms_per_image': float(np.mean(image_ms)),
              'ms_per_image_median': float(np.median(image_ms)),
              'curve': evaluation.curve(), 'images': per_image}
    if boxes_by_image is not None:
        result['n_boxes'] = len(box_ms)
        result['ms_per_box'] = float(np.mean(box_ms)) if box_ms else 0.0
        result['ms_per_box_median'] = float(np.median(box_ms)) if box_ms else 0.0
    timing = f'{result["ms_per_image"]:.1f} ms/image'
    if 'ms_per_box' in result:
        timing += f', {result["ms_per_box"]:.2f} ms/box ({result["n_boxes"]} boxes)'
    print(f'{result["mode"]}: {len(images)} images, {main.n_gt} truths, {main.n_detected} '
          f'detections, {main.n_true_positive} matched at overlap {args.overlap}: precision '
          f'{main.precision:.3f} recall {main.recall:.3f} F {main.f_measure:.3f}; {timing}')
    print('F over overlap: ' + ' '.join(f'{c["threshold"]:.2f}:{c["f_measure"]:.3f}'
                                        for c in result['curve']))
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(result, indent=2))
    if args.plot is not None:
        from cyclist_state_ros.plots import plot_overlap_curves
        title = f'{args.images.name}: {len(images)} images, {main.n_gt} ellipses'
        plot_overlap_curves({'arc-based': result['curve']}, args.plot, args.overlap, title)
        print(f'wrote {args.plot}')
    return 0
