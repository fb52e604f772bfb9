"""recorder: subscribe to topics as raw CDR and write them to an MCAP bag as they arrive.

The bag stays readable if the process is killed (see cyclist_state_ros.data.bag).
"""
from __future__ import annotations

from pathlib import Path
import threading

from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

from cyclist_state_ros.data.bag import BagWriter, message_class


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
