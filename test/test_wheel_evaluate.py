"""`cyclist-state evaluate wheels`: box P/R/F1 against VIA labels, the ellipse metric with the real
fitter, JSON keys, overlays, the no-labels false-positive mode. The detector is replaced by one
that replays fixed boxes, so the numbers are known exactly."""
import json

import cv2
import numpy as np
import pytest

from cyclist_state_ros.cli import main as cli_main
from cyclist_state_ros.core import wheel_detector as wheel_detector_module
from cyclist_state_ros.core.ellipse import ellipse_bounding_box
from cyclist_state_ros.core.ellipse_synth import render_wheel
from cyclist_state_ros.core.types import WHEEL_FRONT, WheelDetection
from cyclist_state_ros.data.via import ViaImage, ViaRegion, write_via


class ReplayDetector:
    """Stands in for WheelDetector: returns the next prepared list of detections per call."""

    queue: list[list[WheelDetection]] = []

    def __init__(self, weights=None, **overrides) -> None:
        self.weights_path = weights

    def detect(self, image, encoding='bgr8'):
        return self.queue.pop(0)

    def describe(self) -> dict:
        return {'weights': None, 'settings': {}, 'training': {}}


@pytest.fixture
def wheel_images(tmp_path):
    rng = np.random.default_rng(4)
    images, truths = {}, []
    for i in range(3):
        wheel = render_wheel(rng, size=80, axis_ratio=0.8, blur_px=0.0, occluder=False,
                             noise_sigma=2.0)
        name = f'wheel_{i}.png'
        cv2.imwrite(str(tmp_path / name), wheel.image)
        images[name] = ViaImage((tmp_path / name).stat().st_size,
                                [ViaRegion.from_ellipse(wheel.ellipse, WHEEL_FRONT)])
        truths.append(wheel.ellipse)
    write_via(tmp_path / 'via_region_data.json', images)
    return tmp_path, truths


def as_detection(box, score=0.9) -> WheelDetection:
    return WheelDetection(*box, score=score)


def test_metrics_json_and_overlays(wheel_images, tmp_path, monkeypatch, capsys):
    folder, truths = wheel_images
    boxes = [ellipse_bounding_box(e) for e in truths]
    ReplayDetector.queue = [
        [as_detection(boxes[0])],  # found
        [as_detection(boxes[1]), as_detection((0, 0, 10, 10), 0.5)],  # found + a false one
        [],  # missed
    ]
    monkeypatch.setattr(wheel_detector_module, 'WheelDetector', ReplayDetector)
    out_json = tmp_path / 'out' / 'wheels.json'
    rc = cli_main(['evaluate', 'wheels', '--images', str(folder), '--via',
                   str(folder / 'via_region_data.json'), '--json', str(out_json),
                   '--overlay', str(tmp_path / 'overlays')])
    assert rc == 0
    result = json.loads(out_json.read_text())
    assert result['n_images'] == 3 and result['n_gt'] == 3
    det = result['detection']
    assert det['precision'] == pytest.approx(2 / 3) and det['recall'] == pytest.approx(2 / 3)
    assert det['f1'] == pytest.approx(2 / 3)
    # The real fitter finds both clean tyres in their boxes; the 10 px false box holds none.
    ell = result['ellipse']
    assert set(ell) >= {'precision', 'recall', 'f1'}
    assert ell['true_positives'] == 2 and ell['recall'] == pytest.approx(2 / 3)
    assert result['center_error_px'] < 2.0 and result['semi_major_error_px'] < 2.0
    assert result['ms_per_frame'] >= 0.0
    assert sorted(p.name for p in (tmp_path / 'overlays').iterdir()) == \
        [f'wheel_{i}_wheels.png' for i in range(3)]
    printed = json.loads(capsys.readouterr().out)
    assert printed['detection'] == det


def test_without_labels_every_detection_is_false(wheel_images, monkeypatch, capsys):
    folder, _ = wheel_images
    ReplayDetector.queue = [[as_detection((5, 5, 30, 30))], [], []]
    monkeypatch.setattr(wheel_detector_module, 'WheelDetector', ReplayDetector)
    rc = cli_main(['evaluate', 'wheels', '--images', str(folder), '--no-ellipses'])
    assert rc == 0
    result = json.loads(capsys.readouterr().out)
    assert result['n_gt'] == 0 and result['detection']['precision'] == 0.0
    assert result['detection']['false_positives'] == 1 and result['ellipse'] is None


def test_missing_inputs_are_named(wheel_images, tmp_path, capsys):
    folder, _ = wheel_images
    (folder / 'wheel_0.png').unlink()
    rc = cli_main(['evaluate', 'wheels', '--images', str(folder), '--via',
                   str(folder / 'via_region_data.json')])
    assert rc == 2 and 'wheel_0.png' in capsys.readouterr().err
    rc = cli_main(['evaluate', 'wheels', '--images', str(tmp_path / 'nope')])
    assert rc == 2 and 'nope' in capsys.readouterr().err


def test_synthetic_root_mode_ignores_hardly_visible_wheels(tmp_path, monkeypatch, capsys):
    from cyclist_state_ros.training.wheel_data import read_training_source

    root = tmp_path / 'synth'
    assert cli_main(['synth', '--scenario', 'multi', '--frames', '2', '--seed', '5', '--out',
                     str(root), '--width', '512', '--height', '256']) == 0
    capsys.readouterr()
    images = read_training_source(root)
    queue, n_demanded = [], 0
    for image in images:
        heights = (image.boxes[:, 3] - image.boxes[:, 1]) * 2048 / 512
        demanded = (image.visible >= 0.5) & (heights >= 10)
        n_demanded += int(demanded.sum())
        # Report every wheel, the ignored ones too: those must not count as false.
        queue.append([as_detection(tuple(b)) for b in image.boxes])
    assert n_demanded > 0
    ReplayDetector.queue = queue
    monkeypatch.setattr(wheel_detector_module, 'WheelDetector', ReplayDetector)
    assert cli_main(['evaluate', 'wheels', '--synthetic', str(root), '--no-ellipses']) == 0
    result = json.loads(capsys.readouterr().out)
    assert result['n_gt'] == n_demanded
    assert result['detection']['precision'] == 1.0 and result['detection']['recall'] == 1.0
    assert cli_main(['evaluate', 'wheels', '--synthetic', str(root), '--images', str(root)]) == 2
