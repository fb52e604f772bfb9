"""collision_predictor: wheel ellipses -> tracked cyclist states and collision warnings.

| dir | topic (parameter)                            | type                                     |
|-----|----------------------------------------------|------------------------------------------|
| in  | /cyclist/ellipses (ellipses_topic)           | cyclist_state_msgs/WheelEllipseArray     |
| in  | /camera/camera_info (camera_info_topic)      | sensor_msgs/CameraInfo (intrinsics)      |
| in  | /vehicle/odometry (odometry_topic)           | nav_msgs/Odometry (twist in base_link)   |
| out | /cyclist/states (states_topic)               | cyclist_state_msgs/CyclistStateArray     |
| out | /cyclist/collision_warnings (warnings_topic) | cyclist_state_msgs/CollisionWarningArray |
| out | /diagnostics                                 | rate, processing time, skipped inputs    |

Both outputs carry the ellipse array's stamp with frame_id base_link. The camera mounting comes
from the camera.* parameters, the intrinsics from CameraInfo (until one arrives, ellipse arrays are
dropped with a throttled warning saying so). Without recent odometry the ego speed is
tracking.default_ego_speed. Every core parameter is declared from the table in
cyclist_state_ros.core.predictor_params (config/collision_predictor.param.yaml).
"""
from __future__ import annotations

import math
import time

from nav_msgs.msg import Odometry
from rclpy.node import Node
from sensor_msgs.msg import CameraInfo

from cyclist_state_msgs.msg import CollisionWarningArray, CyclistStateArray, WheelEllipseArray
from cyclist_state_ros import conversions
from cyclist_state_ros.core.camera import CameraModel
from cyclist_state_ros.core.collision import CollisionPredictor
from cyclist_state_ros.core.predictor_params import (PARAMETERS, default_value,
                                                     predictor_params)
from cyclist_state_ros.core.tracking import FILTERS, CyclistTracker, FrameInput
from cyclist_state_ros.nodes.common import (StageDiagnostics, declare_bool,
                                            declare_camera_mounting, declare_float, declare_int,
                                            declare_str, publisher_events, result_qos, run_node,
                                            subscription_events)


class CollisionPredictorNode(Node):

    def __init__(self) -> None:
        super().__init__('collision_predictor')
        topics = {name: declare_str(self, name, default, f'{kind}', read_only=True)
                  for name, default, kind in (
                      ('ellipses_topic', '/cyclist/ellipses', 'WheelEllipseArray input'),
                      ('camera_info_topic', '/camera/camera_info', 'CameraInfo input'),
                      ('odometry_topic', '/vehicle/odometry', 'Odometry input'),
                      ('states_topic', '/cyclist/states', 'CyclistStateArray output'),
                      ('warnings_topic', '/cyclist/collision_warnings',
                       'CollisionWarningArray output'))}
        self.mount = declare_camera_mounting(self)
        self.odometry_timeout = declare_float(self, 'odometry_timeout_s', 0.5, 0.0, 10.0,
                                              'older odometry is ignored (default ego speed)')
        params = predictor_params({spec.name: self._declare(spec) for spec in PARAMETERS},
                                  'collision_predictor parameters')
        self.tracker = CyclistTracker(params.tracker)
        self.predictor = CollisionPredictor(params.ego, params.collision)
        self.default_ego_speed = params.tracker.default_ego_speed
        self.camera: CameraModel | None = None
        self.odometry: tuple[float, float, float] | None = None  # stamp s, speed, yaw rate

        self.diagnostics = StageDiagnostics(self, 'cyclist state and collision prediction')
        qos = result_qos()
        self.states_pub = self.create_publisher(
            CyclistStateArray, topics['states_topic'], qos,
            event_callbacks=publisher_events(self, topics['states_topic']))
        self.warnings_pub = self.create_publisher(
            CollisionWarningArray, topics['warnings_topic'], qos,
            event_callbacks=publisher_events(self, topics['warnings_topic']))
        self.camera_info_topic = topics['camera_info_topic']
        self.create_subscription(CameraInfo, topics['camera_info_topic'], self._on_camera_info,
                                 qos, event_callbacks=subscription_events(
                                     self, topics['camera_info_topic']))
        self.create_subscription(Odometry, topics['odometry_topic'], self._on_odometry, qos,
                                 event_callbacks=subscription_events(
                                     self, topics['odometry_topic']))
        self.create_subscription(WheelEllipseArray, topics['ellipses_topic'], self._on_ellipses,
                                 qos, event_callbacks=subscription_events(
                                     self, topics['ellipses_topic']))
        self.get_logger().info(
            f"{params.tracker.filter.filter} filter; {topics['ellipses_topic']} + "
            f"{topics['camera_info_topic']} + {topics['odometry_topic']} -> "
            f"{topics['states_topic']}, {topics['warnings_topic']}")

    def _declare(self, spec):
        default = default_value(spec)
        if isinstance(default, bool):
            return declare_bool(self, spec.name, default, spec.description, read_only=True)
        if isinstance(default, int):
            return declare_int(self, spec.name, default, int(spec.low), int(spec.high),
                               spec.description, read_only=True)
        if isinstance(default, float):
            return declare_float(self, spec.name, default, spec.low, spec.high,
                                 spec.description, read_only=True)
        choices = FILTERS if spec.name == 'filter.filter' else ()
        return declare_str(self, spec.name, default, spec.description, choices, read_only=True)

    def _on_camera_info(self, msg: CameraInfo) -> None:
        try:
            camera = conversions.camera_info_to_camera(msg, **self.mount)
        except ValueError as exc:
            self.diagnostics.count_error('bad_camera_info', f'unusable CameraInfo on '
                                         f'{self.camera_info_topic}: {exc}')
            return
        if self.camera is None:
            self.get_logger().info(f'camera {camera.width}x{camera.height}, fx={camera.fx:.1f}')
        self.camera = camera

    def _on_odometry(self, msg: Odometry) -> None:
        speed, yaw_rate = conversions.odometry_to_ego_motion(msg)
        if not (math.isfinite(speed) and math.isfinite(yaw_rate)):
            self.diagnostics.count_error('bad_odometry', f'non-finite odometry twist '
                                         f'({speed}, {yaw_rate})')
            return
        self.odometry = (conversions.stamp_to_ns(msg.header.stamp) * 1e-9, speed, yaw_rate)

    def _ego_motion(self, stamp_s: float) -> tuple[float, float]:
        if self.odometry is not None and abs(stamp_s - self.odometry[0]) <= self.odometry_timeout:
            return self.odometry[1], self.odometry[2]
        self.get_logger().warning(
            f'no odometry within {self.odometry_timeout} s of the image stamp: using the '
            f'configured ego speed {self.default_ego_speed} m/s', throttle_duration_sec=5.0)
        return self.default_ego_speed, 0.0

    def _on_ellipses(self, msg: WheelEllipseArray) -> None:
        if self.camera is None:
            self.get_logger().warning(
                f'waiting for CameraInfo on {self.camera_info_topic}: ellipse arrays are dropped '
                'until the camera intrinsics are known', throttle_duration_sec=5.0)
            return
        start = time.perf_counter()
        stamp_s = conversions.stamp_to_ns(msg.header.stamp) * 1e-9
        ego_speed, ego_yaw_rate = self._ego_motion(stamp_s)
        # The detector's grouping keeps one cyclist's two wheels together where it can tell.
        frame = FrameInput.from_wheels(conversions.msg_to_ellipses(msg))
        step = self.tracker.step(stamp_s, frame, self.camera, ego_speed, ego_yaw_rate)
        for note in step.notes:
            self.get_logger().warning(note)
            if 'backwards' in note:
                self.predictor.reset()
        if step.rejected_wheels:
            self.diagnostics.count_error('bad_ellipse', 'unusable wheel ellipses: '
                                         + '; '.join(step.rejected_wheels))
        warnings = self.predictor.warnings(stamp_s, step.tracks, ego_speed, ego_yaw_rate)
        header = conversions.base_header(msg.header)
        self.states_pub.publish(conversions.states_to_msg(header, step.states))
        self.warnings_pub.publish(conversions.warnings_to_msg(header, warnings))
        self.diagnostics.record(1000.0 * (time.perf_counter() - start))


def main(args: list[str] | None = None) -> int:
    return run_node(CollisionPredictorNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
