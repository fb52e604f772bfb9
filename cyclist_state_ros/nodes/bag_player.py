"""bag_player: publish a bag's topics with their original timing, like `ros2 bag play`."""
from __future__ import annotations

from dataclasses import dataclass
import time
from typing import Callable

from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

from cyclist_state_ros.data.bag import BagError, BagReader, message_class
from cyclist_state_ros.nodes.common import image_publisher_qos


@dataclass
class PlayOptions:
    rate: float = 1.0
    loop: bool = False
    start_s: float = 0.0
    topics: tuple[str, ...] = ()
    wait_for: tuple[str, ...] = ()  # topics that must have a subscriber before playing
    wait_timeout_s: float = 30.0

    def __post_init__(self) -> None:
        if not self.rate > 0:
            raise ValueError(f'--rate must be > 0, got {self.rate}')
        if self.start_s < 0:
            raise ValueError(f'--start must be >= 0, got {self.start_s}')


class BagPlayer(Node):
    """Publishes raw CDR from a bag: no decode/encode on the way, types checked up front."""

    def __init__(self, bag: BagReader, options: PlayOptions, node_name: str = 'bag_player') -> None:
        super().__init__(node_name)
        self.bag = bag
        self.options = options
        topics = options.topics or tuple(bag.topics)
        unknown = [t for t in topics if t not in bag.topics]
        if unknown:
            raise BagError(f'{bag.path}: no topic(s) {unknown}; it has {sorted(bag.topics)}')
        qos = QoSProfile(depth=10, history=HistoryPolicy.KEEP_LAST,
                         reliability=ReliabilityPolicy.RELIABLE)
        self.publishers_by_topic = {
            t: self.create_publisher(message_class(bag.topics[t], f'{bag.path} topic {t}: '), t,
                                     image_publisher_qos() if bag.topics[t] == 'sensor_msgs/msg/Image'
                                     else qos)
            for t in topics}
        self.published = 0

    def wait_for_subscribers(self, spin_once: Callable[[float], None]) -> None:
        deadline = time.monotonic() + self.options.wait_timeout_s
        for topic in self.options.wait_for:
            pub = self.publishers_by_topic.get(topic)
            if pub is None:
                raise BagError(f'{self.bag.path}: cannot wait for {topic}: not in the bag')
            while pub.get_subscription_count() == 0:
                if time.monotonic() > deadline:
                    raise TimeoutError(f'no subscriber on {topic} after '
                                       f'{self.options.wait_timeout_s:.0f} s')
                spin_once(0.05)

    def play(self, should_stop: Callable[[], bool] = lambda: False,
             on_progress: Callable[[int], None] | None = None) -> int:
        """Publish everything once (or forever with loop); returns messages published."""
        while True:
            self._play_once(should_stop, on_progress)
            if not self.options.loop or should_stop():
                return self.published

    def wait_for_delivery(self, timeout_s: float = 5.0) -> bool:
        """Block until reliable subscribers acknowledged everything published.

        Without this a player that exits right after its last publish can take the last
        message down with it before a subscriber read it.
        """
        timeout = Duration(nanoseconds=int(timeout_s * 1e9))
        return all(pub.wait_for_all_acked(timeout) for pub in self.publishers_by_topic.values())

    def _play_once(self, should_stop, on_progress) -> None:
        first_ns = None
        wall_start = None
        start_ns = int(self.options.start_s * 1e9)
        for msg in self.bag.messages(list(self.publishers_by_topic)):
            if first_ns is None:
                first_ns = msg.log_time_ns
            offset_ns = msg.log_time_ns - first_ns - start_ns
            if offset_ns < 0:
                continue
            after_s = offset_ns / 1e9 / self.options.rate
            if wall_start is None:
                # The clock starts at the first message played: reading up to it (the skipped
                # ones, the first chunk) must not be taken out of the intervals after it.
                wall_start = time.monotonic() - after_s
            due = wall_start + after_s
            while (delay := due - time.monotonic()) > 0:
                if should_stop():
                    return
                time.sleep(min(delay, 0.05))
            if should_stop():
                return
            try:
                self.publishers_by_topic[msg.topic].publish(msg.data)
            except Exception:
                # rclpy's Ctrl-C handler can shut the context down between should_stop() and
                # the publish, which then fails: that is the stop, not an error.
                if self.context.ok():
                    raise
                return
            self.published += 1
            if on_progress is not None:
                on_progress(msg.log_time_ns)
