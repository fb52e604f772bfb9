"""wheel_detector: camera image -> cyclist wheel boxes.

| direction | topic (parameter)                   | type                                   |
|-----------|-------------------------------------|----------------------------------------|
| in        | /camera/image_raw (image_topic)     | sensor_msgs/Image bgr8, rgb8, mono8    |
| out       | /cyclist/wheels (wheels_topic)      | cyclist_state_msgs/WheelDetectionArray |
| out       | /diagnostics                        | rate, median/max processing time, skips |

Each output copies the image's header and size. A bad image is skipped with a throttled warning;
processing time is logged (throttled) and published on /diagnostics.
"""
from __future__ import annotations

import time

from rclpy.node import Node
from sensor_msgs.msg import Image

from cyclist_state_msgs.msg import WheelDetectionArray
from cyclist_state_ros import conversions
from cyclist_state_ros.core.wheel_detector import WheelDetector
from cyclist_state_ros.nodes.common import (ImageFormatError, RELIABILITY_CHOICES, StageDiagnostics,
                                            declare_bool, declare_float, declare_int, declare_str,
                                            image_msg_to_array, image_qos, publisher_events,
                                            result_qos, run_node, subscription_events)


class WheelDetectorNode(Node):

    def __init__(self) -> None:
        super().__init__('wheel_detector')
        image_topic = declare_str(self, 'image_topic', '/camera/image_raw', 'camera image input',
                                  read_only=True)
        wheels_topic = declare_str(self, 'wheels_topic', '/cyclist/wheels',
                                   'WheelDetectionArray output', read_only=True)
        reliability = declare_str(self, 'image_reliability', 'best_effort',
                                  'image subscription QoS (best_effort matches any camera)',
                                  RELIABILITY_CHOICES, read_only=True)
        weights = declare_str(self, 'weights', '', 'model weights .pt (config JSON beside it); '
                              'empty = the model shipped in the package', read_only=True)
        device = declare_str(self, 'device', 'cpu', 'torch device', ('cpu', 'cuda'),
                             read_only=True)
        input_scale = declare_float(self, 'input_scale', 0.0, 0.0, 4.0,
                                    'frame resize factor of the base pass; 0 = auto (the frame '
                                    'is resized to the width in the model config, 1024 px for '
                                    'the packaged model)',
                                    read_only=True)
        score_threshold = declare_float(self, 'score_threshold', 0.0, 0.0, 0.99,
                                        'minimum wheel score; 0 = the one in the model config '
                                        '(chosen on validation data)', read_only=True)
        max_detections = declare_int(self, 'max_detections', 64, 1, 1000,
                                     'most wheels reported per image', read_only=True)
        horizon_band = declare_bool(self, 'horizon_band', True,
                                    'second pass at a larger scale over the horizon band, '
                                    'for far (small) wheels', read_only=True)
        threads = declare_int(self, 'num_threads', 1, 1, 16, 'torch CPU threads', read_only=True)
        overrides = dict(input_scale=input_scale, score_threshold=score_threshold or None,
                         max_detections=max_detections, device=device, num_threads=threads)
        if not horizon_band:
            overrides['band_factor'] = 1.0
        self.detector = WheelDetector(weights or None, **overrides)
        self.get_logger().info(f'wheel detector loaded from {self.detector.weights_path} on '
                               f'{device}; {image_topic} -> {wheels_topic}')
        self.diagnostics = StageDiagnostics(self, 'wheel detection')
        self.publisher = self.create_publisher(WheelDetectionArray, wheels_topic, result_qos(),
                                               event_callbacks=publisher_events(self, wheels_topic))
        self.create_subscription(Image, image_topic, self._on_image, image_qos(reliability),
                                 event_callbacks=subscription_events(self, image_topic))

    def _on_image(self, msg: Image) -> None:
        start = time.perf_counter()
        try:
            image = image_msg_to_array(msg)
            detections = self.detector.detect(image, 'mono8' if image.ndim == 2 else 'bgr8')
        except (ImageFormatError, ValueError) as exc:
            self.diagnostics.count_error('bad_image', f'bad image on {msg.header.frame_id!r} at '
                                         f'{msg.header.stamp.sec}.{msg.header.stamp.nanosec:09d}: '
                                         f'{exc}')
            return
        self.publisher.publish(conversions.detections_to_msg(msg.header, msg.width, msg.height,
                                                             detections))
        elapsed_ms = 1000.0 * (time.perf_counter() - start)
        self.diagnostics.record(elapsed_ms)
        summary = self.diagnostics.summary()
        self.get_logger().info(f'{len(detections)} wheels in {elapsed_ms:.1f} ms (median '
                               f'{summary["latency_median_ms"]:.1f} ms over recent frames)',
                               throttle_duration_sec=10.0)


def main(args: list[str] | None = None) -> int:
    return run_node(WheelDetectorNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
