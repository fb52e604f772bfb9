"""The wheel-detector model shipped in the package: present, small, recorded, and it finds wheels in
frames of synthetic sequences it was never trained on (seeds far from the training seeds)."""
import json

import cv2
import numpy as np

from cyclist_state_ros.cli import main as cli_main
from cyclist_state_ros.core.wheel_detector import PACKAGED_WEIGHTS, WheelDetector
from cyclist_state_ros.core.wheel_metrics import PrecisionRecall, match_boxes
from cyclist_state_ros.training.wheel_data import read_training_source


def test_packaged_model_is_small_and_records_its_training():
    assert PACKAGED_WEIGHTS.is_file(), f'{PACKAGED_WEIGHTS} missing: train it (see README)'
    assert PACKAGED_WEIGHTS.stat().st_size <= 20e6
    config = json.loads(PACKAGED_WEIGHTS.with_suffix('.json').read_text())
    training = config['training']
    assert training['command'].startswith('cyclist-state train')
    assert training['steps_done'] == training['steps_planned'] and not training['interrupted']
    assert training['validation']['f1'] > 0.0 and training['train_time_s'] > 0


def test_packaged_model_finds_wheels_in_unseen_synthetic_frames(tmp_path):
    root = tmp_path / 'synth'
    assert cli_main(['synth', '--scenario', 'multi', '--frames', '3', '--fps', '2', '--seed',
                     '777001', '--sequences', '2', '--out', str(root), '--width', '1024',
                     '--height', '512']) == 0
    detector = WheelDetector()
    pr = PrecisionRecall()
    for image in read_training_source(root):
        frame = cv2.imread(str(image.path))
        found = detector.detect(frame)
        boxes = np.array([[d.x_min, d.y_min, d.x_max, d.y_max] for d in found]).reshape(-1, 4)
        heights = (image.boxes[:, 3] - image.boxes[:, 1]) * 2048 / frame.shape[1]
        # The evaluation protocol of training: hardly visible or tiny wheels are not demanded.
        ignore = (image.visible < 0.5) | (heights < 10)
        match = match_boxes(boxes, np.array([d.score for d in found]), image.boxes, ignore)
        pr.add(match.true_positives, match.false_positives, match.false_negatives)
    assert pr.true_positives + pr.false_negatives >= 6, 'scenes without wheels test nothing'
    # Measured with the shipped model: 15 of 15 found, 1 false (the previous model: 12 of 15; its
    # held-out synthetic test F1 is ~0.82; the margin is for renderer changes, not a target).
    assert pr.recall >= 0.65 and pr.precision >= 0.75, pr.to_dict()
