"""CPU latency of the wheel detector on full 2048x1024 frames (a benchmark: prints numbers).

  .venv/bin/python test/bench/wheel_detector_bench.py [--weights PT] [--threads 1] [--frames 50]
      [--image PNG] [--device cpu]

Target (issue 5): median <= 60 ms per 2048x1024 frame on the 2-core development machine, model file
<= 20 MB. Reports the whole detect() call (colour conversion, both passes' resize, network, decode,
merge, grouping) and the network alone per pass. The machine is shared, so the load average at the
start and end is printed too: compare runs only at similar load.
"""
from __future__ import annotations

import argparse
import os
from pathlib import Path
import sys
import time

import cv2
import numpy as np
import torch

from cyclist_state_ros.core.wheel_detector import (PACKAGED_WEIGHTS, WheelDetector, pad_to_multiple,
                                                   resize_for_model, to_tensor)
from cyclist_state_ros.core.wheel_model import count_parameters

REAL_FRAME = Path(__file__).resolve().parents[3] / 'shared' / 'data' / 'tdcb' / \
    'real_frame_leftImg8bit.png'


def stats(ms: list[float]) -> str:
    a = np.asarray(ms)
    return (f'median {np.median(a):6.1f} ms  p90 {np.percentile(a, 90):6.1f}  min {a.min():6.1f}  '
            f'max {a.max():6.1f}  (n={len(a)})')


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--weights', type=Path, default=PACKAGED_WEIGHTS)
    parser.add_argument('--threads', type=int, default=1)
    parser.add_argument('--frames', type=int, default=50)
    parser.add_argument('--image', type=Path, default=REAL_FRAME,
                        help='a 2048x1024 frame (default: the real TDCB frame; random if absent)')
    parser.add_argument('--device', default='cpu')
    args = parser.parse_args()

    if args.image.is_file():
        image = cv2.imread(str(args.image), cv2.IMREAD_COLOR)
        source = str(args.image)
    else:
        image = np.random.default_rng(0).integers(0, 255, (1024, 2048, 3), dtype=np.uint8)
        source = 'random 2048x1024'
    detector = WheelDetector(args.weights, device=args.device, num_threads=args.threads)
    size_mb = args.weights.stat().st_size / 1e6
    print(f'weights {args.weights} ({size_mb:.2f} MB, {count_parameters(detector.model)} '
          f'parameters), device {args.device}, torch threads {torch.get_num_threads()}, '
          f'image {source} {image.shape[1]}x{image.shape[0]}')
    print(f'load average at start: {os.getloadavg()[0]:.2f} (2 cores shared by all users)')
    for _ in range(5):
        detector.detect(image)
    total, n_found = [], 0
    for _ in range(args.frames):
        t0 = time.perf_counter()
        found = detector.detect(image)
        total.append(1000 * (time.perf_counter() - t0))
        n_found = len(found)
    print(f'detect() full frame:  {stats(total)}  [{n_found} wheels]')
    rgb = cv2.cvtColor(image, cv2.COLOR_BGR2RGB)
    for k, (scale, y0, y1, w_in, h_in) in enumerate(detector.pass_geometry(*image.shape[1::-1])):
        prep, net = [], []
        for _ in range(max(10, args.frames // 2)):
            t0 = time.perf_counter()
            inp = pad_to_multiple(resize_for_model(rgb[y0:y1], w_in, h_in), 32)
            x = to_tensor(inp).to(detector.device)
            t1 = time.perf_counter()
            with torch.inference_mode():
                detector.model(x)
            t2 = time.perf_counter()
            prep.append(1000 * (t1 - t0))
            net.append(1000 * (t2 - t1))
        name = 'base' if k == 0 else 'band'
        print(f'  {name} pass rows {y0}-{y1} -> {inp.shape[1]}x{inp.shape[0]}: resize '
              f'{np.median(prep):.1f} ms, network {stats(net)}')
    print(f'load average at end: {os.getloadavg()[0]:.2f}')
    target_ok = np.median(total) <= 60.0 and size_mb <= 20.0
    print(f'target median <= 60 ms and file <= 20 MB: {"met" if target_ok else "NOT met"}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
