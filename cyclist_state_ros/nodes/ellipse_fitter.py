"""ellipse_fitter: camera image + wheel boxes (matched by header stamp) -> wheel ellipses.

| direction | topic (parameter)                      | type                                    |
|-----------|----------------------------------------|-----------------------------------------|
| in        | /camera/image_raw (image_topic)        | sensor_msgs/Image bgr8, rgb8, mono8     |
| in        | /cyclist/wheels (wheels_topic)         | cyclist_state_msgs/WheelDetectionArray  |
| out       | /cyclist/ellipses (ellipses_topic)     | cyclist_state_msgs/WheelEllipseArray    |
| out       | ~/debug_image (debug_topic)            | sensor_msgs/Image overlay (debug_image) |
| out       | /diagnostics                           | rate, processing time, skipped inputs   |

Images and detections are paired by header stamp (core.stamp_sync, queue_size and slop_s). Each
box gets the arc-based fit of core.ellipse_fit; a thin box without a good ellipse (an edge-on
wheel, fit.box_fallback_max_ratio) gets its inscribed ellipse with support 0, other boxes without
one are left out (an ellipse's detection_index says which box it came from). The output carries
the image's header.
A bad image or box is counted and skipped with a throttled warning; no exception escapes.
"""
from __future__ import annotations

from dataclasses import fields
import time

from rclpy.node import Node
from sensor_msgs.msg import Image

from cyclist_state_msgs.msg import WheelDetectionArray, WheelEllipseArray
from cyclist_state_ros import conversions
from cyclist_state_ros.core.ellipse_fit import EllipseFitParams, to_gray, wheel_ellipse_for_box
from cyclist_state_ros.core.overlay import draw_wheels
from cyclist_state_ros.core.stamp_sync import ApproximateStampSync
from cyclist_state_ros.core.types import WheelEllipse
from cyclist_state_ros.nodes.common import (ImageFormatError, RELIABILITY_CHOICES,
                                            StageDiagnostics, array_to_image_msg, declare_bool,
                                            declare_float, declare_int, declare_str,
                                            image_msg_to_array, image_qos, publisher_events,
                                            result_qos, run_node, subscription_events)

_INT_PARAMS = {'min_arc_length', 'work_size', 'max_arcs_per_quadrant'}


class EllipseFitterNode(Node):

    def __init__(self) -> None:
        super().__init__('ellipse_fitter')
        image_topic = declare_str(self, 'image_topic', '/camera/image_raw', 'camera image input',
                                  read_only=True)
        wheels_topic = declare_str(self, 'wheels_topic', '/cyclist/wheels',
                                   'WheelDetectionArray input', read_only=True)
        ellipses_topic = declare_str(self, 'ellipses_topic', '/cyclist/ellipses',
                                     'WheelEllipseArray output', read_only=True)
        # Private: /cyclist/debug_image is the debug_overlay node's whole-pipeline view.
        debug_topic = declare_str(self, 'debug_topic', '~/debug_image',
                                  'boxes + ellipses overlay output (when debug_image is true)',
                                  read_only=True)
        reliability = declare_str(self, 'image_reliability', 'best_effort',
                                  'image subscription QoS (best_effort matches any camera)',
                                  RELIABILITY_CHOICES, read_only=True)
        declare_bool(self, 'debug_image', False,
                     'publish boxes and ellipses drawn over the image (may change at run time)')
        queue_size = declare_int(self, 'queue_size', 10, 1, 100,
                                 'images / detection arrays kept while waiting for a partner',
                                 read_only=True)
        slop_s = declare_float(self, 'slop_s', 0.005, 0.0, 1.0,
                               'largest stamp difference of a matched image and detection array',
                               read_only=True)
        defaults = EllipseFitParams()
        descriptions = EllipseFitParams.descriptions()
        values = {}
        for f in fields(EllipseFitParams):
            low, high = EllipseFitParams.RANGES[f.name]
            name = f'fit.{f.name}'
            if f.name in _INT_PARAMS:
                values[f.name] = declare_int(self, name, getattr(defaults, f.name), int(low),
                                             int(high), descriptions[f.name], read_only=True)
            else:
                values[f.name] = declare_float(self, name, getattr(defaults, f.name), low, high,
                                               descriptions[f.name], read_only=True)
        self.params = EllipseFitParams(**values)
        self.sync = ApproximateStampSync(queue_size, int(round(slop_s * 1e9)), self._on_pair)
        self.diagnostics = StageDiagnostics(self, 'ellipse fitting')
        self.publisher = self.create_publisher(
            WheelEllipseArray, ellipses_topic, result_qos(),
            event_callbacks=publisher_events(self, ellipses_topic))
        self.debug_publisher = self.create_publisher(Image, debug_topic, 2)
        self.create_subscription(Image, image_topic, self._on_image, image_qos(reliability),
                                 event_callbacks=subscription_events(self, image_topic))
        self.create_subscription(WheelDetectionArray, wheels_topic, self._on_wheels,
                                 result_qos(), event_callbacks=subscription_events(self,
                                                                                   wheels_topic))
        self.get_logger().info(f'{image_topic} + {wheels_topic} -> {ellipses_topic} '
                               f'(slop {slop_s * 1000:.1f} ms, queue {queue_size})')

    def _on_image(self, msg: Image) -> None:
        self._feed(0, msg)

    def _on_wheels(self, msg: WheelDetectionArray) -> None:
        self._feed(1, msg)

    def _feed(self, stream: int, msg) -> None:
        try:
            self.sync.add(stream, conversions.stamp_to_ns(msg.header.stamp), msg)
        except Exception as exc:  # noqa: BLE001 - a node callback must never raise
            self.diagnostics.count_error('internal', f'ellipse fitting failed: {exc!r}')

    def _on_pair(self, image_msg: Image, wheels_msg: WheelDetectionArray) -> None:
        start = time.perf_counter()
        stamp = f'{image_msg.header.stamp.sec}.{image_msg.header.stamp.nanosec:09d}'
        try:
            image = image_msg_to_array(image_msg)
            gray = to_gray(image, 'mono8' if image.ndim == 2 else 'bgr8')
        except (ImageFormatError, ValueError) as exc:
            self.diagnostics.count_error('bad_image', f'bad image at {stamp}: {exc}')
            return
        boxes = conversions.msg_to_detections(wheels_msg)
        ellipses: list[WheelEllipse] = []
        for index, box in enumerate(boxes):
            try:
                fitted = wheel_ellipse_for_box(gray, box, self.params)
            except ValueError as exc:
                self.diagnostics.count_error('bad_box', f'bad box {index} at {stamp}: {exc}')
                continue
            except Exception as exc:  # noqa: BLE001 - one box must not cost the frame
                self.diagnostics.count_error('fit_error', f'box {index} at {stamp}: {exc!r}')
                continue
            if fitted is not None:
                fitted.detection_index = index  # wheel and cyclist_index come with the box
                ellipses.append(fitted)
        self.publisher.publish(conversions.ellipses_to_msg(image_msg.header, ellipses))
        if self.get_parameter('debug_image').value:
            overlay = draw_wheels(image, boxes, ellipses)
            self.debug_publisher.publish(array_to_image_msg(overlay, image_msg.header, 'bgr8'))
        elapsed_ms = 1000.0 * (time.perf_counter() - start)
        self.diagnostics.record(elapsed_ms)
        self.get_logger().info(f'{len(ellipses)}/{len(boxes)} wheels fitted in {elapsed_ms:.1f} '
                               f'ms', throttle_duration_sec=10.0)


def main(args: list[str] | None = None) -> int:
    return run_node(EllipseFitterNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
