"""Time per update per cyclist of the collision predictor core (a benchmark: prints numbers).

  .venv/bin/python test/bench/collision_predictor_bench.py [--cyclists 1 2 4 8] [--frames 100]
      [--filter kalman kalman_ct particle]

Target (issue 6): <= 2 ms per update per cyclist (tracker step: geometry, pairing, association,
filter update; plus prediction, TTC, probability and hysteresis) on the 2-core development machine.
Scenes are crossing cyclists (test/collision_sim.py: tyre outlines, CameraModel.project_tyre)
plus 1 px noise, the packaged parameters (config/collision_predictor.param.yaml). The machine is
shared: the load average is printed; compare runs only at similar load.
"""
from __future__ import annotations

import argparse
import math
import os
from pathlib import Path
import sys
import time

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from collision_sim import straight_scene  # noqa: E402

from cyclist_state_ros.core.collision import CollisionPredictor  # noqa: E402
from cyclist_state_ros.core.predictor_params import load_predictor_params  # noqa: E402
from cyclist_state_ros.core.tracking import CyclistTracker, FrameInput  # noqa: E402


def scene_frames(n_cyclists: int, frames: int):
    """n crossing cyclists side by side, merged into one frame list."""
    scenes = [straight_scene((14.0 + 4.0 * k, -3.0 - 0.5 * k), math.pi / 2, 1.0, 2.0,
                             duration=(frames - 1) / 10.0, noise_px=1.0, seed=k)
              for k in range(n_cyclists)]
    merged = []
    for parts in zip(*(s.frames for s in scenes)):
        ellipses = [e for p in parts for e in p.frame.ellipses]
        labels = np.concatenate([p.frame.labels for p in parts])
        merged.append((parts[0].time, FrameInput(ellipses, labels)))
    return scenes[0], merged


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--cyclists', type=int, nargs='+', default=[1, 2, 4, 8])
    parser.add_argument('--frames', type=int, default=100)
    parser.add_argument('--filter', nargs='+', default=['kalman', 'kalman_ct', 'particle'])
    parser.add_argument('--repeat', type=int, default=1,
                        help='passes over each scene, a fresh tracker each (the last is printed; '
                             'test/bench/instructions.sh collision counts one pass)')
    args = parser.parse_args()
    if args.repeat < 0:
        parser.error(f'--repeat must be >= 0, got {args.repeat}')
    params = load_predictor_params()
    print(f'load average {os.getloadavg()[0]:.2f}')
    for name in args.filter:
        tracker_params, collision_params = params.with_filter(name)
        for n in args.cyclists:
            scene, frames = scene_frames(n, args.frames)
            per_cyclist: list[float] = []
            for _ in range(args.repeat):
                tracker = CyclistTracker(tracker_params)
                predictor = CollisionPredictor(params.ego, collision_params)
                per_cyclist = []
                for t, frame in frames:
                    start = time.perf_counter()
                    step = tracker.step(t, frame, scene.camera, scene.ego_speed, 0.0)
                    predictor.warnings(t, step.tracks, scene.ego_speed, 0.0)
                    elapsed = (time.perf_counter() - start) * 1e3
                    if len(step.tracks) == n:  # steady state: every cyclist confirmed
                        per_cyclist.append(elapsed / n)
            if not per_cyclist:
                continue  # --repeat 0: the set-up alone (instructions.sh collision)
            a = np.asarray(per_cyclist)
            print(f'{name:10s} {n:2d} cyclists: median {np.median(a):5.2f} ms/update/cyclist  '
                  f'p95 {np.percentile(a, 95):5.2f}  (n={len(a)})')
    print(f'load average {os.getloadavg()[0]:.2f}')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
