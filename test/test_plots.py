"""Metric plots: real PNGs with the data drawn, clear errors for nothing to plot or a bad name."""
import cv2
import numpy as np
import pytest

from cyclist_state_ros.core.collision_metrics import SequenceResult
from cyclist_state_ros.plots import plot_collision_evaluation, plot_overlap_curves


def read_png(path):
    image = cv2.imread(str(path))
    assert image is not None, f'{path} is not a readable image'
    return image


def test_overlap_curves_are_drawn_per_detector(tmp_path):
    rows = [{'threshold': t, 'precision': 0.9, 'recall': 1.2 - t, 'f_measure': 0.8}
            for t in (0.5, 0.6, 0.7, 0.8, 0.9)]
    out = plot_overlap_curves({'arcs': rows, 'edge drawing': rows[::-1]}, tmp_path / 'f.png',
                              threshold=0.8, title='ellipse_bench')
    image = read_png(out)
    assert image.shape[1] > 600 and image.std() > 10
    with pytest.raises(ValueError, match='no curve'):
        plot_overlap_curves({'arcs': []}, tmp_path / 'empty.png')
    with pytest.raises(ValueError, match='.png'):
        plot_overlap_curves({'arcs': rows}, tmp_path / 'f.jpg')


def test_collision_plot_has_four_panels_with_data(tmp_path):
    rng = np.random.default_rng(0)
    runs = []
    for k in range(6):
        r = SequenceResult(name=f's{k}', scenario='crossing_collision', collides=True,
                           lead_times={'c': None if k == 0 else 1.0 + 0.3 * k},
                           position_errors={h: list(rng.uniform(0.1, 1.0, 20) * (1 + h))
                                            for h in (0.0, 1.0, 2.0)},
                           position_ranges={h: list(rng.uniform(5, 40, 20))
                                            for h in (0.0, 1.0, 2.0)},
                           probability_outcomes=[(float(q), bool(q > 0.5))
                                                 for q in rng.uniform(0, 1, 20)])
        runs.append(r)
    blank = plot_collision_evaluation({'kalman': []}, tmp_path / 'blank.png')
    out = plot_collision_evaluation({'kalman': runs, 'particle': runs[1:]}, tmp_path / 'c.png',
                                    title='200 random scenes')
    image, empty = read_png(out), read_png(blank)
    assert image.shape == empty.shape
    # The same axes with data drawn differ from the empty ones in every panel.
    panels = np.array_split(np.abs(image.astype(int) - empty.astype(int)).sum(axis=2), 4, axis=1)
    assert all((part > 0).mean() > 0.002 for part in panels)
    with pytest.raises(ValueError, match='no results'):
        plot_collision_evaluation({}, tmp_path / 'none.png')
