"""warning_echo: /cyclist/collision_warnings -> the driver-display lines on stdout."""
from __future__ import annotations

import sys
from typing import Callable, TextIO

from rclpy.node import Node

from cyclist_state_msgs.msg import CollisionWarningArray
from cyclist_state_ros import conversions
from cyclist_state_ros.hmi import WarningDisplay
from cyclist_state_ros.nodes.common import declare_str, result_qos, subscription_events


class WarningEcho(Node):

    def __init__(self, out: TextIO = sys.stdout, on_message: Callable | None = None) -> None:
        super().__init__('warning_echo')
        topic = declare_str(self, 'warnings_topic', '/cyclist/collision_warnings',
                            'CollisionWarningArray topic to show')
        self.display = WarningDisplay()
        self.messages = 0
        self._out = out
        self._on_message = on_message
        self.create_subscription(CollisionWarningArray, topic, self._on_warnings, result_qos(),
                                 event_callbacks=subscription_events(self, topic))

    def _on_warnings(self, msg: CollisionWarningArray) -> None:
        self.messages += 1
        stamp_s = conversions.stamp_to_ns(msg.header.stamp) / 1e9
        for line in self.display.update(stamp_s, conversions.msg_to_warnings(msg)):
            print(line, file=self._out, flush=True)
        if self._on_message is not None:
            self._on_message(msg)
