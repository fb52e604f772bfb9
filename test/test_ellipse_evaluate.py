"""`cyclist-state evaluate ellipses` in full-image and box mode, JSON out, bad input named."""
import json

import cv2
import numpy as np
import pytest

from cyclist_state_ros.cli import main
from cyclist_state_ros.core.ellipse_metrics import gt_file_name, write_gt_file
from cyclist_state_ros.core.ellipse_synth import render_wheel
from cyclist_state_ros.data.via import ViaImage, ViaRegion, write_via

KEYS = {'precision', 'recall', 'f_measure', 'ms_per_image', 'n_gt', 'n_detected', 'curve'}


@pytest.fixture
def wheel_set(tmp_path):
    """Three synthetic wheel images with gt files and a VIA file of detector-like boxes."""
    images, gt = tmp_path / 'images', tmp_path / 'gt'
    images.mkdir()
    gt.mkdir()
    rng = np.random.default_rng(4)
    via = {}
    for k in range(3):
        w = render_wheel(rng, size=80, axis_ratio=0.6 + 0.1 * k, blur_px=0, occluder=False)
        name = f'wheel_{k}.png'
        cv2.imwrite(str(images / name), w.image)
        write_gt_file(gt / gt_file_name(name), [w.ellipse])
        via[name] = ViaImage(size=(images / name).stat().st_size,
                             regions=[ViaRegion(box=w.box, shape='rect')])
    write_via(tmp_path / 'via_region_data.json', via)
    return tmp_path


def test_box_mode_and_full_image_mode(wheel_set, tmp_path, capsys):
    out = tmp_path / 'boxes.json'
    assert main(['evaluate', 'ellipses', '--images', str(wheel_set / 'images'),
                 '--gt', str(wheel_set / 'gt'), '--boxes', str(wheel_set / 'via_region_data.json'),
                 '--json', str(out), '--overlay', str(tmp_path / 'overlay'),
                 '--plot', str(tmp_path / 'curve.png')]) == 0
    result = json.loads(out.read_text())
    assert KEYS | {'ms_per_box'} <= set(result)
    assert result['mode'] == 'boxes' and result['n_boxes'] == 3
    assert result['n_gt'] == 3 and result['n_detected'] == 3
    assert result['f_measure'] == 1.0
    assert [c['threshold'] for c in result['curve']][0] == 0.5
    assert len(list((tmp_path / 'overlay').glob('*.png'))) == 3
    assert cv2.imread(str(tmp_path / 'curve.png')) is not None
    assert 'precision 1.000 recall 1.000' in capsys.readouterr().out

    out = tmp_path / 'full.json'
    assert main(['evaluate', 'ellipses', '--images', str(wheel_set / 'images'),
                 '--gt', str(wheel_set / 'gt'), '--overlap', '0.7', '--json', str(out)]) == 0
    result = json.loads(out.read_text())
    assert KEYS <= set(result) and 'ms_per_box' not in result
    assert result['mode'] == 'full_image' and result['overlap'] == 0.7
    assert result['n_gt'] == 3 and result['recall'] > 0.6


def test_bad_input_is_named(wheel_set, tmp_path, capsys):
    assert main(['evaluate', 'ellipses', '--images', str(tmp_path / 'nope'),
                 '--gt', str(wheel_set / 'gt')]) == 2
    assert 'nope' in capsys.readouterr().err
    (wheel_set / 'gt' / gt_file_name('wheel_1.png')).unlink()
    assert main(['evaluate', 'ellipses', '--images', str(wheel_set / 'images'),
                 '--gt', str(wheel_set / 'gt')]) == 2
    assert 'gt_wheel_1.png.txt' in capsys.readouterr().err
    assert main(['evaluate', 'ellipses', '--images', str(wheel_set / 'images'),
                 '--gt', str(wheel_set / 'gt'), '--overlap', '1.5']) == 2


def test_real_benchmark_full_image(shared_data, tmp_path):
    out = tmp_path / 'real.json'
    root = shared_data / 'ellipse_bench'
    assert main(['evaluate', 'ellipses', '--images', str(root / 'images'),
                 '--gt', str(root / 'gt'), '--json', str(out)]) == 0
    result = json.loads(out.read_text())
    assert result['n_gt'] == 24
    # The benchmark reports the real numbers; this is a floor against regressions.
    assert result['recall'] >= 0.6 and result['precision'] >= 0.35
