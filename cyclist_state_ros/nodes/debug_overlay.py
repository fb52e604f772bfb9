"""debug_overlay: the pipeline's results drawn over the camera image, for people to look at.

| dir | topic (parameter)                            | type                                   |
|-----|----------------------------------------------|----------------------------------------|
| in  | /camera/image_raw (image_topic)              | sensor_msgs/Image bgr8, rgb8, mono8    |
| in  | /camera/camera_info (camera_info_topic)      | sensor_msgs/CameraInfo                 |
| in  | /cyclist/wheels (wheels_topic)               | cyclist_state_msgs/WheelDetectionArray |
| in  | /cyclist/ellipses (ellipses_topic)           | cyclist_state_msgs/WheelEllipseArray   |
| in  | /cyclist/states (states_topic)               | cyclist_state_msgs/CyclistStateArray   |
| in  | /cyclist/collision_warnings (warnings_topic) | CollisionWarningArray                  |
| out | /cyclist/debug_image (debug_topic)           | sensor_msgs/Image bgr8 overlay         |
| out | /diagnostics                                 | rate, drawing time, skipped inputs     |

Every stage copies the image's header, so the five inputs are joined by exact stamp
(core.stamp_sync.ExactStampJoin); a frame some stage skipped never completes and is dropped
when a newer one does. Paths and labels are placed with the CameraInfo and the camera mounting
(camera.* parameters: give it the collision_predictor's parameter file so both agree). Output
carries the image's header.
"""
from __future__ import annotations

import time

from rclpy.node import Node
from sensor_msgs.msg import CameraInfo, Image

from cyclist_state_msgs.msg import (CollisionWarningArray, CyclistStateArray, WheelDetectionArray,
                                    WheelEllipseArray)
from cyclist_state_ros import conversions
from cyclist_state_ros.core.camera import CameraModel
from cyclist_state_ros.core.overlay import draw_collision_overlay
from cyclist_state_ros.core.stamp_sync import ExactStampJoin
from cyclist_state_ros.nodes.common import (ImageFormatError, RELIABILITY_CHOICES,
                                            StageDiagnostics, array_to_image_msg,
                                            declare_camera_mounting, declare_int, declare_str,
                                            image_msg_to_array, image_publisher_qos, image_qos,
                                            publisher_events, result_qos, run_node,
                                            subscription_events)

# (parameter, default topic, type, description); the join's stream order is this order.
_JOINED_INPUTS = (
    ('image_topic', '/camera/image_raw', Image, 'camera image input'),
    ('wheels_topic', '/cyclist/wheels', WheelDetectionArray, 'WheelDetectionArray input'),
    ('ellipses_topic', '/cyclist/ellipses', WheelEllipseArray, 'WheelEllipseArray input'),
    ('states_topic', '/cyclist/states', CyclistStateArray, 'CyclistStateArray input'),
    ('warnings_topic', '/cyclist/collision_warnings', CollisionWarningArray,
     'CollisionWarningArray input'),
)


class DebugOverlayNode(Node):

    def __init__(self) -> None:
        super().__init__('debug_overlay')
        topics = {name: declare_str(self, name, default, description, read_only=True)
                  for name, default, _, description in _JOINED_INPUTS}
        camera_info_topic = declare_str(self, 'camera_info_topic', '/camera/camera_info',
                                        'CameraInfo input', read_only=True)
        debug_topic = declare_str(self, 'debug_topic', '/cyclist/debug_image',
                                  'overlay image output', read_only=True)
        reliability = declare_str(self, 'image_reliability', 'best_effort',
                                  'image subscription QoS (best_effort matches any camera)',
                                  RELIABILITY_CHOICES, read_only=True)
        queue_size = declare_int(self, 'queue_size', 10, 1, 100,
                                 'frames kept while waiting for every stage', read_only=True)
        self.mount = declare_camera_mounting(self)
        self.camera: CameraModel | None = None
        self.camera_info_topic = camera_info_topic
        self.join = ExactStampJoin(len(_JOINED_INPUTS), queue_size)
        self.diagnostics = StageDiagnostics(self, 'debug overlay')
        self.publisher = self.create_publisher(Image, debug_topic, image_publisher_qos(),
                                               event_callbacks=publisher_events(self, debug_topic))
        for stream, (name, _, msg_type, _) in enumerate(_JOINED_INPUTS):
            qos = image_qos(reliability) if msg_type is Image else result_qos()
            self.create_subscription(msg_type, topics[name],
                                     lambda msg, k=stream: self._feed(k, msg), qos,
                                     event_callbacks=subscription_events(self, topics[name]))
        self.create_subscription(CameraInfo, camera_info_topic, self._on_camera_info,
                                 result_qos(), event_callbacks=subscription_events(
                                     self, camera_info_topic))
        self.get_logger().info(f"{', '.join(topics.values())} -> {debug_topic}")

    def _on_camera_info(self, msg: CameraInfo) -> None:
        try:
            self.camera = conversions.camera_info_to_camera(msg, **self.mount)
        except ValueError as exc:
            self.diagnostics.count_error('bad_camera_info', f'unusable CameraInfo on '
                                         f'{self.camera_info_topic}: {exc}')

    def _feed(self, stream: int, msg) -> None:
        try:
            dropped = self.join.dropped
            joined = self.join.add(stream, conversions.stamp_to_ns(msg.header.stamp), msg)
            if self.join.dropped > dropped:
                self.diagnostics.count_error('incomplete_frame', 'a frame without every stage\'s '
                                             'output was not drawn (a stage skipped it)')
            if joined is not None:
                self._draw(*joined)
        except Exception as exc:  # noqa: BLE001 - a node callback must never raise
            self.diagnostics.count_error('internal', f'overlay failed: {exc!r}')

    def _draw(self, image_msg: Image, wheels_msg, ellipses_msg, states_msg, warnings_msg) -> None:
        start = time.perf_counter()
        try:
            image = image_msg_to_array(image_msg)
        except ImageFormatError as exc:
            stamp = conversions.stamp_to_ns(image_msg.header.stamp) * 1e-9
            self.diagnostics.count_error('bad_image', f'bad image at {stamp:.3f}: {exc}')
            return
        if self.camera is None:
            self.get_logger().warning(f'no CameraInfo on {self.camera_info_topic} yet: drawing '
                                      'without paths', throttle_duration_sec=5.0)
        canvas = draw_collision_overlay(image, conversions.msg_to_detections(wheels_msg),
                                        conversions.msg_to_ellipses(ellipses_msg),
                                        conversions.msg_to_states(states_msg),
                                        conversions.msg_to_warnings(warnings_msg), self.camera)
        self.publisher.publish(array_to_image_msg(canvas, image_msg.header, 'bgr8'))
        self.diagnostics.record(1000.0 * (time.perf_counter() - start))


def main(args: list[str] | None = None) -> int:
    return run_node(DebugOverlayNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
