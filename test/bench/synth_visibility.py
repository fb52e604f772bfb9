"""Distribution of the ground-truth visible_fraction per scenario and wheel, and render time.

  .venv/bin/python test/bench/synth_visibility.py [--scenarios same_direction crossing_clear]
      [--seeds 8] [--frames 20] [--width 1024 --height 512]

Renders `frames` frames (10 fps) of seeds 1..N of each scenario, prints per scenario and wheel
(rear/front) the count and quantiles of visible_fraction of the wheels at least 12 px tall, the
share below 0.9 and 0.5, then the render rate and the time spent in the ground-truth measurement
(_wheel_truth) per frame, wall; rates also per CPU second. Timings are of this process on a shared machine: compare runs made
back to back.
"""
from __future__ import annotations

import argparse
import sys
import time

import numpy as np
from tqdm import tqdm

from cyclist_state_ros.core.camera import tdcb_default_camera
from cyclist_state_ros.core.types import WHEEL_REAR
from cyclist_state_ros.data.synth.render import SequenceRenderer
from cyclist_state_ros.data.synth.scenarios import sample_scene


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--scenarios', nargs='+', default=['same_direction', 'crossing_clear'])
    parser.add_argument('--seeds', type=int, default=8)
    parser.add_argument('--frames', type=int, default=20)
    parser.add_argument('--width', type=int, default=1024)
    parser.add_argument('--height', type=int, default=512)
    args = parser.parse_args()
    if args.seeds < 1 or args.frames < 1:
        parser.error('--seeds and --frames must be at least 1')
    cam = tdcb_default_camera(args.width, args.height)
    render_s = render_cpu_s = truth_s = 0.0
    rendered = 0
    jobs = [(s, seed) for s in args.scenarios for seed in range(1, args.seeds + 1)]
    fractions: dict[tuple[str, str], list[float]] = {}
    try:
        for scenario, seed in tqdm(jobs, desc='sequences'):
            scene = sample_scene(scenario, seed, args.frames, 10.0, cam)
            renderer = SequenceRenderer(scene, cam, seed)
            timed = renderer._wheel_truth

            def wheel_truth(*a, _timed=timed):
                nonlocal truth_s
                t0 = time.perf_counter()
                out = _timed(*a)
                truth_s += time.perf_counter() - t0
                return out

            renderer._wheel_truth = wheel_truth
            for i in range(args.frames):
                t0, c0 = time.perf_counter(), time.process_time()
                frame = renderer.render(i)
                render_s += time.perf_counter() - t0
                render_cpu_s += time.process_time() - c0
                rendered += 1
                for wt in frame.truth.wheels:
                    if 2 * wt.ellipse.semi_major < 12:
                        continue
                    key = (scenario, 'rear' if wt.wheel == WHEEL_REAR else 'front')
                    fractions.setdefault(key, []).append(wt.visible_fraction)
    except KeyboardInterrupt:
        print('interrupted: partial results', file=sys.stderr)
    print(f'{"scenario":<16} {"wheel":<6} {"n":>5} {"p10":>6} {"p25":>6} {"median":>6} '
          f'{"p75":>6} {"mean":>6} {"<0.9":>6} {"<0.5":>6}')
    for (scenario, wheel), vals in sorted(fractions.items()):
        v = np.array(vals)
        q = np.quantile(v, [0.1, 0.25, 0.5, 0.75])
        print(f'{scenario:<16} {wheel:<6} {len(v):>5} ' + ' '.join(f'{x:6.3f}' for x in q)
              + f' {v.mean():6.3f} {np.mean(v < 0.9):6.1%} {np.mean(v < 0.5):6.1%}')
    if rendered:
        print(f'{rendered} frames {args.width}x{args.height}: {rendered / render_s:.2f} frames/s '
              f'rendering ({rendered / render_cpu_s:.2f} per CPU second), ground-truth wheels '
              f'{1000 * truth_s / rendered:.2f} ms/frame')
    return 0


if __name__ == '__main__':
    sys.exit(main())
