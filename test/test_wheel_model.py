"""WheelNet shapes, target encoding <-> decoding, grouping, front/rear labels, the two-pass detector."""
import math

import numpy as np
import pytest
import torch

from cyclist_state_ros.core.types import WHEEL_FRONT, WHEEL_REAR, WHEEL_UNKNOWN
from cyclist_state_ros.core.wheel_detector import (DetectorSettings, WheelDetector, box_iou,
                                                   decode_outputs, group_cyclists, image_to_rgb,
                                                   wheel_labels)
from cyclist_state_ros.core.wheel_metrics import PrecisionRecall, match_boxes
from cyclist_state_ros.core.wheel_model import (NUM_OUTPUTS, STRIDE, WheelNet, WheelNetConfig,
                                                count_parameters)
from cyclist_state_ros.training.wheel_targets import CropLabels, encode_batch


def test_model_output_shape_and_size():
    model = WheelNet().eval()
    with torch.no_grad():
        out = model(torch.zeros(2, 3, 64, 128))
    assert out.shape == (2, NUM_OUTPUTS, 64 // STRIDE, 128 // STRIDE)
    # Untrained heatmap starts at the focal-loss prior p = 0.1 everywhere (no random detections).
    assert torch.allclose(torch.sigmoid(out[:, 0]).mean(), torch.tensor(0.1), atol=0.05)
    assert count_parameters(model) * 4 < 20e6  # float32 weights far under the 20 MB budget


def test_architecture_config_round_trip_and_errors():
    cfg = WheelNetConfig(stage_channels=(16, 32, 64, 96))
    assert WheelNetConfig.from_dict(cfg.to_dict()) == cfg
    with pytest.raises(ValueError, match='malformed WheelNet'):
        WheelNetConfig.from_dict({'stem_channels': 8})


def _head_from_targets(targets, grid_h, grid_w) -> torch.Tensor:
    """A 'perfect' head output: sharp peaks at the positives, exact regressions there."""
    out = torch.full((1, NUM_OUTPUTS, grid_h, grid_w), -20.0)
    out[:, 1:] = 0.0
    for k in range(len(targets.batch_index)):
        y, x = int(targets.cell_y[k]), int(targets.cell_x[k])
        out[0, 0, y, x] = 20.0
        out[0, 1, y, x] = 5.0 if targets.front[k] > 0.5 else -5.0
        out[0, 2:4, y, x] = targets.log_size[k]
        out[0, 4:6, y, x] = targets.offset[k]
        out[0, 6:8, y, x] = targets.group[k]
    return out


def test_encode_then_decode_recovers_boxes_labels_and_centres():
    boxes = np.array([[40.0, 30.0, 80.0, 90.0], [100.0, 28.0, 138.0, 88.0], [10.0, 5.0, 14.0, 9.0]])
    centre = np.array([(60.0 + 119.0) / 2, (60.0 + 58.0) / 2])
    labels = CropLabels(boxes=boxes, wheel=np.array([WHEEL_REAR, WHEEL_FRONT, WHEEL_UNKNOWN]),
                        group_centers=np.array([centre, centre, [np.nan, np.nan]]),
                        ignore=np.array([False, False, True]))
    targets = encode_batch([labels], 32, 48)
    assert len(targets.batch_index) == 2  # the ignored wheel is no positive
    assert float(targets.heatmap.max()) == pytest.approx(1.0)
    # The ignored wheel's box is switched off in the heatmap loss; elsewhere the weight is 1.
    assert float(targets.heatmap_weight[0, 1:3, 2:4].max()) == 0.0
    assert float(targets.heatmap_weight[0, 20, 40]) == 1.0
    out = _head_from_targets(targets, 32, 48)
    raw = decode_outputs(out, 0.5, 10)[0]
    order = np.argsort(raw.boxes[:, 0])
    np.testing.assert_allclose(raw.boxes[order], boxes[:2], atol=1e-3)
    np.testing.assert_allclose(raw.group_centers, np.array([centre, centre]), atol=1e-3)
    assert raw.p_front[order][1] > 0.99 and raw.p_front[order][0] < 0.01


def test_decode_respects_threshold_and_max_detections():
    out = torch.full((1, NUM_OUTPUTS, 16, 16), -20.0)
    out[:, 1:] = 0.0
    for i, logit in enumerate([3.0, 2.0, 1.0, -1.0]):
        out[0, 0, 2 + 3 * i, 5] = logit
    raw = decode_outputs(out, 0.5, 10)[0]
    assert len(raw.scores) == 3  # sigmoid(-1) < 0.5
    assert list(np.round(raw.scores, 3)) == [round(1 / (1 + math.exp(-v)), 3) for v in (3, 2, 1)]
    assert len(decode_outputs(out, 0.5, 2)[0].scores) == 2


def test_grouping_pairs_mutual_wheels_and_leaves_loners():
    boxes = np.array([[0, 0, 20, 20], [30, 0, 50, 20], [200, 0, 220, 20], [400, 0, 420, 20.0]])
    centers = np.array([[25, 10], [26, 11], [300, 10], [600, 10.0]])
    groups = group_cyclists(boxes, centers, 0.6)
    assert groups[0] == groups[1]
    assert len({groups[0], groups[2], groups[3]}) == 3
    labels = wheel_labels(np.array([0.3, 0.9, 0.55, 0.1]), groups, 0.15)
    assert list(labels) == [WHEEL_REAR, WHEEL_FRONT, WHEEL_UNKNOWN, WHEEL_REAR]


def test_pair_with_equal_front_scores_is_unknown():
    groups = np.array([0, 0])
    assert list(wheel_labels(np.array([0.8, 0.75]), groups, 0.15)) == [WHEEL_UNKNOWN] * 2


class _FixedHead(torch.nn.Module):
    """Stands in for WheelNet: one wheel peak at a given input position for each pass."""

    def __init__(self, peaks: dict) -> None:
        super().__init__()
        self.peaks = peaks  # input height -> (cx, cy, w, h) in input px

    def forward(self, x):
        _, _, h, w = x.shape
        out = torch.full((1, NUM_OUTPUTS, h // STRIDE, w // STRIDE), -20.0)
        out[:, 1:] = 0.0
        if h in self.peaks:
            cx, cy, bw, bh = self.peaks[h]
            ix, iy = int(cx // STRIDE), int(cy // STRIDE)
            out[0, 0, iy, ix] = 10.0
            out[0, 2, iy, ix] = math.log(bw / STRIDE)
            out[0, 3, iy, ix] = math.log(bh / STRIDE)
            out[0, 4, iy, ix] = cx / STRIDE - ix
            out[0, 5, iy, ix] = cy / STRIDE - iy
        return out


def test_detector_maps_both_passes_back_to_frame_pixels():
    det = WheelDetector(model=WheelNet())
    passes = det.pass_geometry(2048, 1024)
    assert passes[0] == (0.5, 0, 1024, 1024, 512)
    scale, y0, y1, w_in, h_in = passes[1]
    assert scale == 0.75 and w_in == 1536 and h_in % 32 == 0 and y0 < 0.4 * 1024 < 0.6 * 1024 < y1
    # A near wheel in the base pass, a far one in the band pass.
    det.model = _FixedHead({512: (100.0, 180.0, 40.0, 48.0), h_in: (600.0, 60.0, 10.0, 12.0)})
    found = det.detect(np.zeros((1024, 2048, 3), np.uint8))
    boxes = sorted([d.x_min, d.y_min, d.x_max, d.y_max] for d in found)
    # Pixel-index coordinates: input pixel i's centre lies at frame (i + 0.5) / scale - 0.5.
    np.testing.assert_allclose(boxes[0], np.array([160, 312, 240, 408]) + 0.5, atol=1e-3)
    sy = h_in / (y1 - y0)  # the band's rows are resized to a whole number of 32-row blocks
    to_y = lambda v: y0 + (v + 0.5) / sy - 0.5  # noqa: E731
    to_x = lambda v: (v + 0.5) / 0.75 - 0.5  # noqa: E731
    np.testing.assert_allclose(boxes[1], [to_x(595), to_y(54), to_x(605), to_y(66)], atol=1e-3)


def test_detector_settings_are_validated():
    with pytest.raises(ValueError, match='score_threshold'):
        WheelDetector(model=WheelNet(), score_threshold=1.5)
    with pytest.raises(ValueError, match='device'):
        DetectorSettings(device='tpu').validate()
    with pytest.raises(ValueError, match='small_wheel_px'):
        DetectorSettings(small_wheel_px=0.0).validate()
    with pytest.raises(FileNotFoundError, match='weights not found'):
        WheelDetector('/nonexistent/wheels.pt')


def test_image_encodings():
    bgr = np.zeros((16, 16, 3), np.uint8)
    bgr[..., 0] = 255
    assert image_to_rgb(bgr, 'bgr8')[0, 0].tolist() == [0, 0, 255]
    assert image_to_rgb(bgr, 'rgb8')[0, 0].tolist() == [255, 0, 0]
    assert image_to_rgb(np.full((16, 16), 7, np.uint8), 'mono8')[0, 0].tolist() == [7, 7, 7]
    assert image_to_rgb(bgr[:, :, ::-1], 'bgr8').flags['C_CONTIGUOUS']
    with pytest.raises(ValueError, match='uint8'):
        image_to_rgb(bgr.astype(np.float32))
    with pytest.raises(ValueError, match='mono8 image must be'):
        image_to_rgb(bgr, 'mono8')
    with pytest.raises(ValueError, match='encoding'):
        image_to_rgb(bgr, 'yuv422')
    with pytest.raises(ValueError, match='too small'):
        image_to_rgb(np.zeros((4, 4, 3), np.uint8))


def test_box_matching_with_ignored_truths():
    gt = np.array([[0, 0, 10, 10], [20, 0, 30, 10], [50, 0, 60, 10.0]])
    ignore = np.array([False, False, True])
    dets = np.array([[0, 0, 10, 11], [0, 0, 10, 10], [51, 0, 60, 10], [100, 0, 110, 10.0]])
    m = match_boxes(dets, np.array([0.9, 0.8, 0.7, 0.6]), gt, ignore)
    assert (m.true_positives, m.false_positives, m.false_negatives) == (1, 2, 1)
    assert m.false_positive_indices == [1, 3]  # the duplicate and the stray; not the ignored one
    pr = PrecisionRecall()
    pr.add(m.true_positives, m.false_positives, m.false_negatives)
    assert pr.precision == pytest.approx(1 / 3) and pr.recall == pytest.approx(0.5)
    assert box_iou(gt[:1], gt[:1])[0, 0] == pytest.approx(1.0)


def test_bad_weights_file_is_named(tmp_path):
    bad = tmp_path / 'wheels.pt'
    bad.write_bytes(b'garbage')
    with pytest.raises(ValueError, match='wheels.pt: not a wheel detector weights file'):
        WheelDetector(bad)


def test_merge_drops_nested_and_doubled_boxes_but_keeps_overlapping_wheel_pairs():
    from cyclist_state_ros.core.wheel_detector import RawDetections

    boxes = np.array([[100, 100, 140, 180.0],   # a wheel
                      [110, 120, 130, 160],     # its hub, nested: dropped
                      [102, 101, 141, 181],     # the same wheel again (IoU 0.90): dropped
                      [96, 110, 138, 196],      # a doubled, taller peak of it (IoU 0.64): dropped
                      [114, 96, 152, 172],      # the rear wheel behind it (front view, IoU 0.44): kept
                      [300, 100, 340, 180]])    # the band pass's copy of another wheel ...
    band = np.array([[301, 101, 341, 181.0]])  # ... IoU > 0.5 across passes: dropped
    base = RawDetections(boxes, np.array([0.9, 0.8, 0.7, 0.65, 0.6, 0.5]), np.full(6, 0.5),
                         np.zeros((6, 2)))
    far = RawDetections(band, np.array([0.4]), np.full(1, 0.5), np.zeros((1, 2)))
    merged = WheelDetector._merge([(0, base), (1, far)])
    np.testing.assert_allclose(merged.boxes, boxes[[0, 4, 5]])
