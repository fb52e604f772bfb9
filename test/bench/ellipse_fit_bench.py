"""Time per crop of the wheel ellipse fitter alone (a benchmark: prints numbers), and the workload
whose machine instructions `test/bench/instructions.sh ellipse` counts.

  .venv/bin/python test/bench/ellipse_fit_bench.py [--crops 300] [--seed 0]
      [--synth-root DIR [--sequences PATTERN]] [--repeat 1]

Crops are the ellipse benchmark's (test/bench/ellipse_benchmark.py, which also runs OpenCV's
detectors and needs build/venv-bench): the own wheel drawer's (core/ellipse_synth.py), or with
--synth-root the wheels of a `cyclist-state synth` set with a detector-like box. This one runs
in the project's .venv. --repeat 0 makes and converts the crops without fitting them (the
instruction count's baseline). Target (issue 4): median <= 5 ms per crop on the 2-core
development machine. The machine is shared: the load average is printed; compare runs only at
similar load.
"""
from __future__ import annotations

import argparse
import os
from pathlib import Path
import sys
import time

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from ellipse_benchmark import _synthetic_wheel_crops  # noqa: E402

from cyclist_state_ros.core.ellipse_fit import (EllipseFitParams, fit_wheel_ellipse,  # noqa: E402
                                                to_gray)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--crops', type=int, default=300)
    parser.add_argument('--seed', type=int, default=0)
    parser.add_argument('--synth-root', type=Path, default=None,
                        help='crops of this synth set (default: the own wheel drawer)')
    parser.add_argument('--sequences', default='*', help='fnmatch pattern on sequence names')
    parser.add_argument('--repeat', type=int, default=1,
                        help='fits per crop (the first is timed); 0: make the crops only')
    args = parser.parse_args(argv)
    if args.crops < 1 or args.repeat < 0:
        parser.error('--crops must be >= 1 and --repeat >= 0')
    source = 'renderer' if args.synth_root is not None else 'wheels'
    params = EllipseFitParams()
    times, fitted, crops = [], 0, 0
    for image, box, _, _ in _synthetic_wheel_crops(source, args.crops, args.seed,
                                                   args.synth_root, sequences=args.sequences):
        gray = to_gray(image)
        crops += 1
        for k in range(args.repeat):
            start = time.perf_counter()
            result = fit_wheel_ellipse(gray, box, params)
            if k == 0:
                times.append(1000.0 * (time.perf_counter() - start))
                fitted += result is not None
    print(f'load average {os.getloadavg()[0]:.2f}')
    if times:
        print(f'{source} crops: {crops}, fitted {fitted}; median {np.median(times):.2f} ms per '
              f'crop, mean {np.mean(times):.2f}, p95 {np.percentile(times, 95):.2f}')
    else:
        print(f'{source} crops: {crops} made, none fitted (--repeat 0)')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
