"""Overlap of filled ellipses, one-to-one matching, P/R/F, and the gt_<image>.txt files."""
import math

import numpy as np
import pytest

from cyclist_state_ros.core.ellipse_metrics import (CURVE_THRESHOLDS, DetectionEvaluation,
                                                    ellipse_overlap, gt_file_name, match_greedy,
                                                    overlap_matrix, read_gt_file, write_gt_file)
from cyclist_state_ros.core.types import Ellipse


def test_overlap_of_concentric_circles_is_the_area_ratio():
    assert ellipse_overlap(Ellipse(0, 0, 10, 10, 0), Ellipse(0, 0, 9, 9, 0)) == pytest.approx(
        0.81, abs=0.003)
    same = Ellipse(5, 7, 30, 10, 0.4)
    assert ellipse_overlap(same, same) == pytest.approx(1.0, abs=0.003)


def test_overlap_of_crossed_ellipses_matches_the_closed_form():
    # Two equal ellipses at right angles: intersection = 4 a b atan(b / a) (closed form).
    a, b = 20.0, 8.0
    inter = 4 * a * b * math.atan(b / a)
    expected = inter / (2 * math.pi * a * b - inter)
    got = ellipse_overlap(Ellipse(50, 50, a, b, 0.0), Ellipse(50, 50, a, b, math.pi / 2))
    assert got == pytest.approx(expected, abs=0.004)


def test_disjoint_and_shifted_ellipses():
    assert ellipse_overlap(Ellipse(0, 0, 5, 5, 0), Ellipse(100, 0, 5, 5, 0)) == 0.0
    # Shifting a circle of radius 50 by 1 px keeps the overlap high.
    assert ellipse_overlap(Ellipse(0, 0, 50, 50, 0), Ellipse(1, 0, 50, 50, 0)) == pytest.approx(
        0.9748, abs=0.003)


def test_greedy_matching_is_one_to_one_by_overlap():
    overlaps = np.array([[0.90, 0.85],
                         [0.95, 0.10],
                         [0.20, 0.81]])
    matches = match_greedy(overlaps, 0.8)
    # 0.95 first, then 0.90 is blocked (truth 0 taken), 0.85 pairs detection 0 with truth 1.
    assert sorted((d, g) for d, g, _ in matches) == [(0, 1), (1, 0)]
    assert match_greedy(overlaps, 0.96) == []
    assert match_greedy(np.zeros((0, 3)), 0.5) == []


def test_evaluation_counts_and_curve():
    gt = [Ellipse(20, 20, 10, 8, 0.3), Ellipse(80, 80, 20, 5, 1.0)]
    dets = [Ellipse(20.2, 20, 10, 8, 0.3),        # good (overlap 0.975)
            Ellipse(80, 80, 20, 4, 1.0),          # overlap 0.8 exactly: (4/5)
            Ellipse(150, 150, 5, 5, 0.0)]         # false positive
    ev = DetectionEvaluation(threshold=0.8)
    ev.add_image(dets, gt)
    ev.add_image([], [Ellipse(10, 10, 5, 5, 0)])  # a missed one in a second image
    main = ev.main
    assert (main.n_detected, main.n_gt) == (3, 3)
    assert main.n_true_positive in (1, 2)          # 0.8 +- rasterisation
    curve = ev.curve()
    assert [c['threshold'] for c in curve] == list(CURVE_THRESHOLDS)
    assert curve[0]['n_true_positive'] == 2 and curve[-1]['n_true_positive'] == 1
    assert curve[0]['precision'] == pytest.approx(2 / 3)
    assert curve[0]['recall'] == pytest.approx(2 / 3)
    assert curve[0]['f_measure'] == pytest.approx(2 / 3)
    assert overlap_matrix(dets, gt).shape == (3, 2)


def test_gt_file_round_trip_and_one_based_centres(tmp_path):
    ellipses = [Ellipse(10.25, 20.5, 5, 9, 0.25), Ellipse(0, 0, 3, 3, 3.0)]
    path = tmp_path / gt_file_name('img_01.jpg')
    assert path.name == 'gt_img_01.jpg.txt'
    write_gt_file(path, ellipses)
    lines = path.read_text().splitlines()
    assert lines[0] == '2'
    # Written 1-based: x + 1, y + 1; a >= b with the angle turned by pi / 2.
    assert [float(v) for v in lines[1].split()] == pytest.approx(
        [11.25, 21.5, 9, 5, 0.25 + math.pi / 2], abs=1e-4)
    back = read_gt_file(path)
    for a, b in zip(ellipses, back):
        assert (b.center_x, b.center_y, b.semi_major, b.semi_minor, b.angle) == pytest.approx(
            (a.center_x, a.center_y, a.semi_major, a.semi_minor, a.angle), abs=1e-4)
    zero_based = read_gt_file(path, one_based=False)
    assert zero_based[0].center_x == pytest.approx(11.25)


@pytest.mark.parametrize('text, message', [
    ('', 'empty'), ('two\n', 'not an ellipse count'), ('2\n1 2 3 4 0\n', 'says 2'),
    ('1\n1 2 x 4 0\n', 'expected'), ('1\n1 2 0 4 0\n', 'a, b > 0')])
def test_bad_gt_files_name_the_file(tmp_path, text, message):
    path = tmp_path / 'gt_bad.png.txt'
    path.write_text(text)
    with pytest.raises(ValueError, match=message) as info:
        read_gt_file(path)
    assert 'gt_bad.png.txt' in str(info.value)


def test_real_benchmark_gt_files_read(shared_data):
    root = shared_data / 'ellipse_bench'
    total = 0
    for image in sorted((root / 'images').iterdir()):
        ellipses = read_gt_file(root / 'gt' / gt_file_name(image.name))
        total += len(ellipses)
        assert all(e.semi_major >= e.semi_minor > 0 and 0 <= e.angle < math.pi for e in ellipses)
    assert total == 24
