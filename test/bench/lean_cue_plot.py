"""How the bicycle's lean shows a turn before the heading does: a figure for the README.

  .venv/bin/python test/bench/lean_cue_plot.py [--out docs/lean_cue.png]

Two renderer scenes from the training seeds (ground-truth ellipses with 1 px noise, Kalman):
a rider turning across the car's path (turn_across_10) and a weaving rider who never comes near
it (same_direction_10). For the rider's track it plots the true yaw rate, the yaw rate the wheels'
lean gives each frame, the slope of the track's heading (what the predictor had before), and the
bar a turn must clear (min_observed_turn_rate or lean_weave_gate x the rider's weave; the
lean's run must also turn the heading more than the weave's earlier swings did,
lean_swing_gate, not drawn); the first WARNING with and without the lean cue is marked. Prints
the warning times.
"""
from __future__ import annotations

import argparse
import dataclasses
import math
from pathlib import Path

import numpy as np

from cyclist_state_ros.core.collision import CollisionPredictor
from cyclist_state_ros.core.collision_metrics import _match
from cyclist_state_ros.core.predictor_params import load_predictor_params
from cyclist_state_ros.core.tracking import CyclistTracker
from cyclist_state_ros.core.types import LEVEL_WARNING
from cyclist_state_ros.data.collision_eval_data import synthetic_jobs
from cyclist_state_ros.plots import _pyplot, _save

REPO = Path(__file__).resolve().parents[2]
GRAVITY = 9.81


def trace(scenario: str, seed: int, use_lean: bool) -> dict:
    """Per frame of the scene's first cyclist: true and observed yaw rates, and the warnings."""
    from cyclist_state_ros.core.camera import tdcb_default_camera
    from cyclist_state_ros.data.synth.scenarios import sample_scene

    seq = synthetic_jobs(1, seed, scenario, 60, 10.0, 2048, 1024, 1.0, 0.3,
                         np.random.default_rng(seed))[0]()
    spec = sample_scene(scenario, seed, 60, 10.0, tdcb_default_camera(2048, 1024)).cyclists[0]
    truth = spec.motion.state(np.array([f.time for f in seq.frames]))
    tracker_params, collision_params = load_predictor_params().with_filter('kalman')
    collision_params = dataclasses.replace(collision_params, use_lean_turn_rate=use_lean)
    tracker = CyclistTracker(tracker_params)
    predictor = CollisionPredictor(seq.ego, collision_params)
    out = {'t': [], 'true': [], 'lean': [], 'heading': [], 'gate': [], 'warning': None,
           'collision': spec.collision_time}
    for k, f in enumerate(seq.frames):
        step = tracker.step(f.time, f.frame, seq.camera, f.ego_speed, f.ego_yaw_rate)
        warnings = predictor.warnings(f.time, step.tracks, f.ego_speed, f.ego_yaw_rate)
        states = np.array([[s.x, s.y] for s in step.states]).reshape(-1, 2)
        cyclists = np.array([[c.x, c.y] for c in f.cyclists]).reshape(-1, 2)
        for si, ti in _match(states, cyclists, 2.0):
            if f.cyclists[ti].trackid != spec.trackid:
                continue
            track = next(t for t in step.tracks if t.id == step.states[si].id)
            lean = track.lean_turn_rate(collision_params.lean_window,
                                        collision_params.lean_weave_window)
            heading_rate, _ = track.turn_rate(collision_params.turn_window)
            gate = collision_params.min_observed_turn_rate
            if math.isfinite(lean.weave):
                gate = max(gate, collision_params.lean_weave_gate * lean.weave)
            out['t'].append(f.time)
            out['true'].append(GRAVITY * math.tan(truth['lean'][k]) / max(truth['speed'][k], 0.1))
            out['lean'].append(lean.omega if math.isfinite(lean.sigma) else math.nan)
            out['heading'].append(heading_rate)
            out['gate'].append(gate)
            if out['warning'] is None and any(w.cyclist_id == track.id
                                              and w.level >= LEVEL_WARNING for w in warnings):
                out['warning'] = f.time
    return out


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--out', type=Path, default=REPO / 'docs' / 'lean_cue.png')
    args = parser.parse_args()
    plt = _pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(13, 4.2), sharey=True)
    for ax, (scenario, seed, title) in zip(axes, [
            ('turn_across', 10, 'turn_across_10: a rider turns across the car'),
            ('same_direction', 10, 'same_direction_10: a weaving rider, no collision')]):
        with_lean, without = trace(scenario, seed, True), trace(scenario, seed, False)
        t = np.array(with_lean['t'])
        ax.plot(t, with_lean['true'], 'k-', lw=2, label='true yaw rate')
        ax.plot(t, with_lean['lean'], 'o-', ms=3, color='tab:blue', label='from the lean')
        ax.plot(t, with_lean['heading'], '-', color='tab:orange', label='heading slope')
        g = np.array(with_lean['gate'])
        ax.plot(t, g, '--', color='tab:gray', label='turn bar (+-)')
        ax.plot(t, -g, '--', color='tab:gray')
        for key, run, color in (('with lean', with_lean, 'tab:blue'),
                                ('heading only', without, 'tab:orange')):
            if run['warning'] is not None:
                ax.axvline(run['warning'], color=color, ls=':', lw=2,
                           label=f'first WARNING, {key}')
            print(f'{scenario}_{seed}: first WARNING {key}: {run["warning"]}, '
                  f'contact {run["collision"]}')
        if with_lean['collision'] is not None:
            ax.axvline(with_lean['collision'], color='tab:red', lw=2, label='contact')
        ax.set_title(title)
        ax.set_xlabel('time (s)')
        ax.set_ylim(-1.2, 1.2)
        ax.grid(alpha=0.3)
    axes[0].set_ylabel('yaw rate (rad/s)')
    axes[0].legend(fontsize=8, loc='lower left')
    fig.tight_layout()
    print(f'wrote {_save(fig, args.out)}')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
