"""recorder: subscribe to topics as raw CDR and write them to an MCAP bag as they arrive; and
the video recorder, writing the debug overlay to an MP4.

The bag stays readable if the process is killed (see cyclist_state_ros.data.bag).
"""
from __future__ import annotations

from pathlib import Path
import threading

import cv2
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import Image

from cyclist_state_ros import conversions
from cyclist_state_ros.core.overlay import to_bgr_canvas
from cyclist_state_ros.data.bag import BagWriter, message_class
from cyclist_state_ros.data.video import StampedVideoWriter
from cyclist_state_ros.nodes.common import image_msg_to_array, image_qos


class Recorder(Node):

    def __init__(self, out: Path, topics: dict[str, str], node_name: str = 'recorder') -> None:
        super().__init__(node_name)
        self.writer = BagWriter(out)
        self._lock = threading.Lock()
        # Best effort matches reliable and best-effort publishers alike.
        qos = QoSProfile(depth=50, history=HistoryPolicy.KEEP_LAST,
                         reliability=ReliabilityPolicy.BEST_EFFORT)
        for topic, msgtype in topics.items():
            self.writer.add_topic(topic, msgtype)
            self.create_subscription(message_class(msgtype, f'record topic {topic}: '), topic,
                                     lambda data, t=topic, m=msgtype: self._write(t, m, data),
                                     qos, raw=True)

    def _write(self, topic: str, msgtype: str, data: bytes) -> None:
        with self._lock:
            self.writer.write_raw(topic, msgtype, self.get_clock().now().nanoseconds, data)

    def close(self) -> None:
        with self._lock:
            self.writer.close()


class VideoRecorder(Node):
    """Writes an image topic (the debug overlay) to an MP4 at the stream's own rate."""

    def __init__(self, out: Path, topic: str = '/cyclist/debug_image', fps: float | None = None,
                 node_name: str = 'video_recorder') -> None:
        super().__init__(node_name)
        self.video = StampedVideoWriter(out, fps)
        self.topic = topic
        self.last_stamp_ns = -1
        self._lock = threading.Lock()
        self.create_subscription(Image, topic, self._on_image, image_qos('best_effort'))

    def _on_image(self, msg: Image) -> None:
        stamp_ns = conversions.stamp_to_ns(msg.header.stamp)
        try:
            frame = to_bgr_canvas(image_msg_to_array(msg))
            with self._lock:
                self.video.add(stamp_ns, frame)
        except (ValueError, cv2.error) as exc:  # never out of a callback
            self.get_logger().warning(f'{self.topic} frame at {stamp_ns * 1e-9:.3f} not '
                                      f'written: {exc}', throttle_duration_sec=2.0)
        self.last_stamp_ns = max(self.last_stamp_ns, stamp_ns)

    def close(self) -> int:
        with self._lock:
            return self.video.close()
