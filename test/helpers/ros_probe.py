"""A test-side ROS participant with its own Context: subscribe, publish, spin until a condition."""
from __future__ import annotations

import time
from typing import Callable

import rclpy
from rclpy.executors import SingleThreadedExecutor


class RosProbe:
    """Use as `with RosProbe('name') as probe:`; probe.node creates publishers/subscriptions."""

    def __init__(self, name: str) -> None:
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node(name, context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)

    def spin_until(self, condition: Callable[[], bool], timeout: float,
                   check: Callable[[], None] | None = None) -> bool:
        """Spin until condition() is true (True) or timeout seconds pass (False)."""
        deadline = time.monotonic() + timeout
        while not condition():
            if time.monotonic() > deadline:
                return False
            self.executor.spin_once(timeout_sec=0.05)
            if check is not None:
                check()
        return True

    def spin_for(self, seconds: float) -> None:
        self.spin_until(lambda: False, seconds)

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)

    def __enter__(self) -> 'RosProbe':
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def reported_errors(diagnostics: list, node_name: str, kind: str) -> int:
    """Highest errors.<kind> count a node reported in the /diagnostics arrays received."""
    values = [int(kv.value) for array in diagnostics for status in array.status
              if status.name.startswith(f'{node_name}:') for kv in status.values
              if kv.key == f'errors.{kind}']
    return max(values, default=0)
