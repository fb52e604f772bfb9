"""The wheel_detector node over real DDS: bgr8 / rgb8 / mono8 in, WheelDetectionArray out with the
image's header and size, bad images skipped without a crash, timing on /diagnostics."""
import os
import subprocess
import sys
from pathlib import Path

from diagnostic_msgs.msg import DiagnosticArray
import numpy as np
import pytest
import torch

from cyclist_state_msgs.msg import WheelDetectionArray
from cyclist_state_ros import conversions
from cyclist_state_ros.core.wheel_detector import WheelDetector
from cyclist_state_ros.core.wheel_model import WheelNet
from cyclist_state_ros.nodes.common import array_to_image_msg, image_qos, result_qos

sys.path.insert(0, str(Path(__file__).resolve().parent / 'helpers'))
from ros_probe import RosProbe  # noqa: E402
from sensor_msgs.msg import Image  # noqa: E402


@pytest.fixture(scope='module')
def busy_weights(tmp_path_factory) -> Path:
    """An untrained net whose heatmap bias is raised so it reports many (deterministic) wheels."""
    torch.manual_seed(0)
    model = WheelNet()
    with torch.no_grad():
        model.head[-1].bias[0] = 2.0
    path = tmp_path_factory.mktemp('weights') / 'busy.pt'
    torch.save({'architecture': model.config.to_dict(), 'state_dict': model.state_dict()}, path)
    return path


def frame(seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return rng.integers(0, 255, (256, 512, 3), dtype=np.uint8)


def test_node_publishes_detections_for_each_encoding_and_survives_bad_images(busy_weights):
    node = subprocess.Popen(
        [sys.executable, '-m', 'cyclist_state_ros.nodes.wheel_detector', '--ros-args',
         '-p', f'weights:={busy_weights}', '-p', 'max_detections:=20',
         '-p', 'image_reliability:=reliable'],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=os.environ.copy())
    received: list[WheelDetectionArray] = []
    diagnostics: list[DiagnosticArray] = []
    try:
        with RosProbe('wheel_node_probe') as probe:
            pub = probe.node.create_publisher(Image, '/camera/image_raw', image_qos('reliable'))
            sub = probe.node.create_subscription(WheelDetectionArray, '/cyclist/wheels',
                                                 received.append, result_qos())
            probe.node.create_subscription(DiagnosticArray, '/diagnostics', diagnostics.append,
                                           10)
            matched = probe.spin_until(lambda: pub.get_subscription_count() > 0
                                       and sub.get_publisher_count() > 0, 60,
                                       check=lambda: node.poll() is None or pytest.fail(
                                           f'node exited: {node.stdout.read()}'))
            assert matched, 'wheel_detector never matched the probe'
            bgr = frame(1)
            inputs = [('bgr8', bgr), ('rgb8', bgr[:, :, ::-1]),
                      ('mono8', bgr[:, :, 1].copy())]
            bad = array_to_image_msg(bgr, conversions.make_header(5, 'camera_optical'))
            bad.data = bad.data[:100]  # truncated: must be skipped, not crash the node
            for i, (encoding, image) in enumerate(inputs[:2]):
                header = conversions.make_header(1_000_000_000 * (i + 1) + 7, 'camera_optical')
                pub.publish(array_to_image_msg(image, header, encoding))
                assert probe.spin_until(lambda: len(received) == i + 1, 30), 'no detections'
            pub.publish(bad)
            header = conversions.make_header(3_000_000_000, 'cam_mono')
            pub.publish(array_to_image_msg(inputs[2][1], header, 'mono8'))
            assert probe.spin_until(lambda: len(received) == 3, 30)
            assert probe.spin_until(lambda: any(
                any(kv.key == 'errors.bad_image' and kv.value == '1' for kv in s.values)
                for d in diagnostics for s in d.status), 10), 'bad image not reported'
            assert node.poll() is None
    finally:
        node.terminate()
        out, _ = node.communicate(timeout=20)
    assert [m.header.stamp.sec for m in received] == [1, 2, 3]
    assert received[0].header.stamp.nanosec == 7 and received[2].header.frame_id == 'cam_mono'
    assert all((m.image_width, m.image_height) == (512, 256) for m in received)
    # Same detections as the core detector on the same pixels; rgb8 decodes to the same image.
    expected = WheelDetector(busy_weights, max_detections=20).detect(bgr, 'bgr8')
    assert len(expected) > 0
    for msg in received[:2]:
        got = conversions.msg_to_detections(msg)
        assert len(got) == len(expected)
        np.testing.assert_allclose([[d.x_min, d.y_min, d.x_max, d.y_max, d.score] for d in got],
                                   [[d.x_min, d.y_min, d.x_max, d.y_max, d.score]
                                    for d in expected], atol=1e-3)
    assert 'bad image' in out and 'skipped' in out
