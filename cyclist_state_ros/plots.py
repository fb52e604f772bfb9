"""Metric plots written by `cyclist-state evaluate ... --plot OUT.png` (matplotlib, no display)."""
from __future__ import annotations

from pathlib import Path
from typing import Mapping, Sequence

import numpy as np

from cyclist_state_ros.core.collision_metrics import (HORIZONS_S, SequenceResult,
                                                    probability_calibration)


def _pyplot():
    import matplotlib
    matplotlib.use('Agg')  # files only: no display on a car computer or a CI runner
    import matplotlib.pyplot as plt
    return plt


def check_plot_path(path: Path) -> Path:
    """The plot's path, or ValueError naming it when it is not a .png."""
    path = Path(path)
    if path.suffix.lower() != '.png':
        raise ValueError(f'{path}: plots are written as .png')
    return path


def _save(fig, path: Path) -> Path:
    path = check_plot_path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    _pyplot().close(fig)
    return path


def plot_overlap_curves(curves: Mapping[str, Sequence[dict]], path: Path,
                        threshold: float | None = None, title: str = '') -> Path:
    """Precision, recall and F-measure against the ellipse overlap threshold, one line style per
    detector (curves: name -> rows with threshold, precision, recall, f_measure)."""
    if not curves or not all(curves.values()):
        raise ValueError('no curve to plot')
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    colors = plt.rcParams['axes.prop_cycle'].by_key()['color']
    for (name, rows), color in zip(curves.items(), colors * len(curves)):
        t = [r['threshold'] for r in rows]
        ax.plot(t, [r['f_measure'] for r in rows], '-o', color=color, ms=3, label=f'{name} F')
        ax.plot(t, [r['precision'] for r in rows], '--', color=color, lw=1, label=f'{name} P')
        ax.plot(t, [r['recall'] for r in rows], ':', color=color, lw=1, label=f'{name} R')
    if threshold is not None:
        ax.axvline(threshold, color='grey', lw=0.8)
    ax.set(xlabel='overlap threshold', ylabel='score', ylim=(0, 1.02), title=title)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, ncol=max(1, len(curves)))
    fig.tight_layout()
    return _save(fig, path)


def plot_collision_evaluation(results: Mapping[str, Sequence[SequenceResult]], path: Path,
                              min_lead_s: float = 1.0, title: str = '') -> Path:
    """Four panels, each filter in its colour: warning lead times of the colliding cyclists
    (misses counted in the legend), prediction error against horizon (median and 90th
    percentile), the 1 s error against the cyclist's range, and the predicted collision
    probability's calibration (observed rate against the prediction, per bin)."""
    if not results:
        raise ValueError('no results to plot')
    plt = _pyplot()
    fig, (ax_lead, ax_horizon, ax_range, ax_calib) = plt.subplots(1, 4, figsize=(17, 4))
    colors = plt.rcParams['axes.prop_cycle'].by_key()['color']
    for k, (name, runs) in enumerate(results.items()):
        color = colors[k % len(colors)]
        leads = [lt for r in runs for lt in r.lead_times.values()]
        warned = np.array([lt for lt in leads if lt is not None])
        missed = len(leads) - len(warned)
        if len(leads):
            bins = np.arange(0.0, max(4.0, float(warned.max(initial=0.0)) + 0.25), 0.25)
            ax_lead.hist(warned, bins=bins, histtype='step', color=color, lw=1.5,
                         label=f'{name}: {len(warned)}/{len(leads)} warned, {missed} missed')
        medians, p90 = [], []
        for h in HORIZONS_S:
            errs = [e for r in runs for e in r.position_errors.get(h, [])]
            medians.append(np.median(errs) if errs else np.nan)
            p90.append(np.percentile(errs, 90) if errs else np.nan)
        ax_horizon.plot(HORIZONS_S, medians, '-o', color=color, label=f'{name} median')
        ax_horizon.plot(HORIZONS_S, p90, '--', color=color, lw=1, label=f'{name} p90')
        err = np.array([e for r in runs for e in r.position_errors.get(1.0, [])])
        rng = np.array([d for r in runs for d in r.position_ranges.get(1.0, [])])
        if len(err):
            ax_range.scatter(rng, err, s=3, alpha=0.25, color=color)
            edges = np.arange(0.0, rng.max() + 5.0, 5.0)
            idx = np.digitize(rng, edges)
            centers = [0.5 * (edges[i - 1] + edges[i]) for i in range(1, len(edges))
                       if np.any(idx == i)]
            meds = [np.median(err[idx == i]) for i in range(1, len(edges)) if np.any(idx == i)]
            ax_range.plot(centers, meds, '-', color=color, lw=2, label=f'{name} median')
        calib = probability_calibration([o for r in runs for o in r.probability_outcomes])
        used = [b for b in calib['bins'] if b['samples']]
        if used:
            ax_calib.plot([b['mean_probability'] for b in used],
                          [b['observed_rate'] for b in used], '-o', color=color,
                          label=f"{name}: Brier {calib['brier_score']:.3f}")
    for lead in sorted({min_lead_s, 1.5}):
        ax_lead.axvline(lead, color='grey', lw=0.8, ls='--')
    ax_lead.set(xlabel='first WARNING before contact (s)', ylabel='colliding cyclists',
                title='warning lead time')
    ax_horizon.set(xlabel='prediction horizon (s)', ylabel='position error (m)',
                   title='predicted position error')
    ax_range.set(xlabel='cyclist range (m)', ylabel='1 s position error (m)',
                 title='1 s error by range', yscale='log')
    ax_calib.plot([0.0, 1.0], [0.0, 1.0], color='grey', lw=0.8, ls='--')
    ax_calib.set(xlabel='predicted collision probability', xlim=(0.0, 1.0), ylim=(0.0, 1.02),
                 ylabel='observed: in the footprint within the horizon',
                 title='probability calibration')
    for ax in (ax_lead, ax_horizon, ax_range, ax_calib):
        ax.grid(alpha=0.3)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=7)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    return _save(fig, path)
