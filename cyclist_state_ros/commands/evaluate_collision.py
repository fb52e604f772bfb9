"""`cyclist-state evaluate collision`: cyclist state and collision warnings against ground truth.

Sources of sequences: --synth N (scenes drawn by the renderer's scenario module,
cyclist_state_ros.data.synth.scenarios, ground truth computed from them without rendering images)
or --bags DIR (rosbag2 folders with /ground_truth/* topics, e.g. from `cyclist-state tdcb2bag`).
Inputs to the predictor: --source gt (ground-truth wheel ellipses with pixel noise added and
wheels below --min-visible dropped) or --source pipeline (wheel detector + ellipse fitter on the
images; bags only).
"""
from __future__ import annotations

import argparse
from pathlib import Path
import re

FILTER_CHOICES = ('kalman', 'kalman_ct', 'particle', 'both', 'all')


def add_arguments(parser: argparse.ArgumentParser) -> None:
    src = parser.add_mutually_exclusive_group(required=True)
    src.add_argument('--bags', type=Path, help='folder of rosbag2 folders (or one bag) with '
                     '/ground_truth/* topics')
    src.add_argument('--synth', type=int, metavar='N', help='evaluate on N synthetic scenes')
    parser.add_argument('--seed', type=int, default=0, help='first seed of the synthetic scenes')
    parser.add_argument('--scenario', default='random',
                        help="synthetic scenario name, 'random' (one drawn per seed) or "
                             "'canonical' (N scenes of every named scenario)")
    parser.add_argument('--frames', type=int, default=60, help='frames per synthetic scene')
    parser.add_argument('--fps', type=float, default=10.0, help='frame rate of synthetic scenes')
    parser.add_argument('--width', type=int, default=2048,
                        help='synthetic image width (px; default as `cyclist-state synth`)')
    parser.add_argument('--height', type=int, default=1024, help='synthetic image height (px)')
    parser.add_argument('--render-truth', action='store_true',
                        help='synthetic ground truth from the renderer (occlusion-aware visible '
                             'fractions; renders every frame, ~0.1 s each) instead of geometry')
    parser.add_argument('--source', choices=('gt', 'pipeline'), default='gt',
                        help='ground-truth ellipses (with noise) or detector + fitter on images')
    parser.add_argument('--weights', type=Path, default=None,
                        help='--source pipeline: wheel detector weights (default: the packaged '
                             'model)')
    parser.add_argument('--filter', choices=FILTER_CHOICES, default='both',
                        help="'both' = kalman and particle side by side; 'all' adds kalman_ct")
    parser.add_argument('--pixel-noise', type=float, default=1.0,
                        help='std (px) of the noise added to ground-truth ellipse parameters')
    parser.add_argument('--min-visible', type=float, default=0.3,
                        help='drop ground-truth wheels with a smaller visible fraction')
    parser.add_argument('--params', type=Path, default=None,
                        help='collision_predictor parameter YAML (default: the packaged one)')
    parser.add_argument('--min-lead', type=float, default=1.0,
                        help='lead time (s) a warning needs to count for recall_at_*_lead')
    parser.add_argument('--json', type=Path, default=None, help='write the summary JSON here')
    parser.add_argument('--plot', type=Path, default=None, metavar='OUT.png',
                        help='plot lead times, error against horizon and 1 s error against range')
    parser.add_argument('--video', type=Path, default=None, metavar='DIR',
                        help='write each sequence, per filter, as an MP4 seen from above: the '
                             'car, the tracks in their warning colours with their predicted '
                             'paths, the ground truth')


def _build_sequences(args: argparse.Namespace):
    from cyclist_state_ros.data import collision_eval_data as data
    rng = data.noise_rng(args.seed)
    if args.synth is not None:
        if args.synth < 1:
            raise ValueError(f'--synth must be >= 1, got {args.synth}')
        if args.source == 'pipeline':
            raise ValueError('--source pipeline needs images: render scenes with `cyclist-state '
                             'synth`, pack them with `cyclist-state tdcb2bag` and pass --bags')
        return data.synthetic_jobs(args.synth, args.seed, args.scenario, args.frames, args.fps,
                                   args.width, args.height, args.pixel_noise, args.min_visible,
                                   rng, render_truth=args.render_truth)
    return data.bag_jobs(args.bags, args.source, args.pixel_noise, args.min_visible, rng,
                         weights=args.weights)


def run(args: argparse.Namespace) -> int:
    import json
    import math
    import signal

    from tqdm import tqdm

    from cyclist_state_ros.core.collision_metrics import run_sequence, summarize
    from cyclist_state_ros.core.predictor_params import load_predictor_params

    if args.pixel_noise < 0:
        raise ValueError(f'--pixel-noise must be >= 0, got {args.pixel_noise}')
    if not 0.0 <= args.min_visible <= 1.0:
        raise ValueError(f'--min-visible must be in [0, 1], got {args.min_visible}')
    if args.plot is not None:
        from cyclist_state_ros.plots import check_plot_path
        check_plot_path(args.plot)
    filters = {'both': ['kalman', 'particle'], 'all': ['kalman', 'kalman_ct', 'particle']}.get(
        args.filter, [args.filter])
    base = load_predictor_params(args.params)
    if args.video is not None:
        if args.video.exists() and not args.video.is_dir():
            raise ValueError(f'--video {args.video}: exists and is not a folder')
        args.video.mkdir(parents=True, exist_ok=True)
    jobs = _build_sequences(args)
    interrupted = False

    def stop(*_):
        nonlocal interrupted
        interrupted = True

    previous = signal.signal(signal.SIGINT, stop)
    results = {name: [] for name in filters}
    skipped: list[str] = []
    videos = 0
    try:
        for job in tqdm(jobs, desc='sequences', unit='seq', total=len(jobs)):
            if interrupted:
                break
            try:
                seq = job()
            except data_errors() as exc:
                skipped.append(str(exc))
                continue
            for name in filters:
                tracker_params, collision_params = base.with_filter(name)
                video = (None if args.video is None else TopViewVideo(
                    args.video / f'{_file_stem(seq.name)}_{name}.mp4', seq, name,
                    collision_params.horizon_s, collision_params.margin_m))
                try:
                    results[name].append(run_sequence(seq, tracker_params, collision_params,
                                                      should_stop=lambda: interrupted,
                                                      on_frame=video))
                finally:
                    if video is not None:
                        video.close()
                        videos += 1
    finally:
        signal.signal(signal.SIGINT, previous)
    summary = {name: summarize(res, args.min_lead) for name, res in results.items()}
    out = summary[filters[0]] if len(filters) == 1 else dict(summary)
    meta = {'source': args.source, 'pixel_noise_px': args.pixel_noise,
            'min_visible': args.min_visible, 'interrupted': interrupted, 'skipped': skipped}
    if args.synth is not None:
        import hashlib
        from cyclist_state_ros.data.synth import scenarios
        # The scene draws are only reproducible with the same scenario module.
        digest = hashlib.sha1(Path(scenarios.__file__).read_bytes()).hexdigest()[:12]
        meta.update(synth=args.synth, seed=args.seed, scenario=args.scenario,
                    frames=args.frames, fps=args.fps, width=args.width, height=args.height,
                    render_truth=args.render_truth, scenario_module_sha1=digest)
    else:
        meta.update(bags=str(args.bags))
    out = {**out, 'run': meta}

    # dict.fromkeys: --min-lead 1.5 names the same recall twice.
    keys = [*dict.fromkeys(['sequences', 'recall', f'recall_at_{args.min_lead:g}s_lead',
                            'recall_at_1.5s_lead']),
            'lead_time_median_s', 'lead_time_min_s', 'false_alarm_rate',
            'cyclist_false_alarm_rate', 'position_error_0s_median_m',
            'position_error_1s_median_m', 'position_error_2s_median_m',
            'position_error_0s_median_m_within_20m', 'position_error_1s_median_m_within_20m',
            'position_error_2s_median_m_within_20m', 'position_error_1s_median_m_track_age_1s',
            'heading_error_median_deg', 'speed_error_median_mps', 'ms_per_update']

    def fmt(v):
        if v is None:
            return '-'
        return f'{v:.3f}' if isinstance(v, float) and math.isfinite(v) else str(v)

    print(f"{'metric':40s}" + ''.join(f'{n:>12s}' for n in filters))
    for k in keys:
        print(f'{k:40s}' + ''.join(f'{fmt(summary[n].get(k)):>12s}' for n in filters))
    # Is the filter's uncertainty, and the probability drawn from it, what the errors are? A
    # consistent filter: NEES median 3.36 of the 4-dof state, 95 % within the 95 % ellipsoids.
    nested = [('collision_probability_brier', ('collision_probability_calibration', 'brier_score')),
              ('state_nees_median', ('state_nees', 'state', 'median')),
              ('position_nees_within_95', ('state_nees', 'position', 'within_95')),
              ('velocity_nees_within_95', ('state_nees', 'velocity', 'within_95'))]
    for label, path in nested:
        print(f'{label:40s}' + ''.join(f'{fmt(_dig(summary[n], path)):>12s}' for n in filters))
    for n in filters:
        if summary[n]['false_alarms']:
            print(f"{n}: false alarms in {', '.join(summary[n]['false_alarms'])}")
    for n in filters:
        for role, st in sorted(summary[n]['per_collision_role'].items()):
            print(f"{n}: {role}: warned {st['warned']}/{st['collisions']}, "
                  f"{st[f'warned_{args.min_lead:g}s']} with >= {args.min_lead:g} s lead, "
                  f"{st['warned_1.5s']} with >= 1.5 s; lead median "
                  f"{fmt(st['lead_time_median_s'])} s, min {fmt(st['lead_time_min_s'])} s")
    if skipped:
        print(f'skipped {len(skipped)} sequence(s): ' + '; '.join(skipped[:5]))
    if interrupted:
        print('interrupted: the summary covers the sequences finished so far')
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(out, indent=2, allow_nan=False, default=str))
        print(f'wrote {args.json}')
    if args.video is not None:
        print(f'wrote {videos} video(s) to {args.video}')
    if args.plot is not None:
        from cyclist_state_ros.plots import plot_collision_evaluation
        source = f'{args.synth} synthetic scenes (seed {args.seed})' if args.synth is not None \
            else str(args.bags)
        plot_collision_evaluation(results, args.plot, args.min_lead,
                                  f'{source}, {args.source} ellipses')
        print(f'wrote {args.plot}')
    return 130 if interrupted else 0


def _dig(summary: dict, path: tuple[str, ...]):
    for key in path:
        summary = summary[key]
    return summary


def _file_stem(name: str) -> str:
    return re.sub(r'[^A-Za-z0-9_.-]+', '_', name).strip('._') or 'sequence'


class TopViewVideo:
    """One sequence's run under one filter, drawn from above each frame with the frame's
    wheel ground points (core.overlay.draw_top_view), as an MP4 at the sequence's frame rate:
    run_sequence's on_frame. close() finishes the file."""

    def __init__(self, path: Path, seq, filter_name: str, horizon_s: float,
                 margin_m: float) -> None:
        import numpy as np
        from cyclist_state_ros.core.overlay import TopView
        from cyclist_state_ros.data.video import StampedVideoWriter
        self.writer = StampedVideoWriter(path)
        self.seq, self.filter_name, self.margin_m = seq, filter_name, margin_m
        self.future_s = np.arange(1.0, horizon_s + 1e-9)  # where the car will be, each second
        self.view = TopView()

    def __call__(self, frame, step, warnings) -> None:
        import math
        from cyclist_state_ros.core.collision import ego_poses
        from cyclist_state_ros.core.overlay import draw_top_view
        from cyclist_state_ros.core.types import CyclistState
        truth = [CyclistState(c.trackid, c.x, c.y, c.speed * math.cos(c.heading),
                              c.speed * math.sin(c.heading), c.heading, c.speed)
                 for c in frame.cyclists]
        contact = {trackid: t - frame.time for trackid, t in self.seq.collision_times.items()
                   if t is not None}
        future = ego_poses(frame.ego_speed, frame.ego_yaw_rate, self.future_s)
        canvas = draw_top_view(self.view, self.seq.ego, step.states, warnings, truth, contact,
                               f'{self.seq.name} {self.filter_name} {frame.time:.1f}s',
                               self.margin_m, future, step.wheel_points)
        self.writer.add(int(round(frame.time * 1e9)), canvas)

    def close(self) -> int:
        return self.writer.close()


def data_errors() -> tuple[type[BaseException], ...]:
    from cyclist_state_ros.data.collision_eval_data import SequenceUnusable
    return (SequenceUnusable,)
