"""Every cyclist_state_msgs type crosses between two separate processes over real DDS."""
import math
import os
import subprocess
import sys
from pathlib import Path

from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

sys.path.insert(0, str(Path(__file__).resolve().parent / 'helpers'))
from message_samples import sample_messages  # noqa: E402
from ros_probe import RosProbe  # noqa: E402


def fields_equal(a, b) -> bool:
    if hasattr(a, 'get_fields_and_field_types'):
        return all(fields_equal(getattr(a, f), getattr(b, f)) for f in a.get_fields_and_field_types())
    if isinstance(a, float) and isinstance(b, float):
        return a == b or (math.isinf(a) and math.isinf(b) and (a > 0) == (b > 0))
    if isinstance(a, (list, tuple)) or hasattr(a, '__array__'):
        return len(a) == len(b) and all(fields_equal(x, y) for x, y in zip(a, b))
    return a == b


def test_every_message_type_crosses_processes():
    expected = sample_messages()
    child = subprocess.Popen([sys.executable, str(Path(__file__).parent / 'helpers' /
                                                  'publish_samples.py')], env=os.environ.copy())
    received = {}
    qos = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)

    def child_alive() -> None:
        assert child.poll() in (None, 0), 'publisher process failed'

    try:
        with RosProbe('message_sample_receiver') as probe:
            for name, msg in expected.items():
                probe.node.create_subscription(type(msg), f'/msgtest/{name}',
                                               lambda m, n=name: received.setdefault(n, m), qos)
            probe.spin_until(lambda: len(received) == len(expected), 40, check=child_alive)
    finally:
        child.terminate()
        child.wait(timeout=10)
    assert sorted(received) == sorted(expected)
    for name, msg in expected.items():
        assert fields_equal(received[name], msg), name
    assert received['CollisionWarningArray'].max_level == 2
    assert math.isinf(received['CollisionWarningArray'].warnings[1].time_to_collision)


def test_message_constants_match_core():
    from cyclist_state_msgs.msg import CollisionWarning, WheelDetection
    from cyclist_state_ros.core import types
    assert (WheelDetection.WHEEL_UNKNOWN, WheelDetection.WHEEL_FRONT, WheelDetection.WHEEL_REAR) \
        == (types.WHEEL_UNKNOWN, types.WHEEL_FRONT, types.WHEEL_REAR)
    assert (CollisionWarning.LEVEL_NONE, CollisionWarning.LEVEL_CAUTION,
            CollisionWarning.LEVEL_WARNING, CollisionWarning.LEVEL_CRITICAL) == (0, 1, 2, 3)
    assert types.LEVEL_CRITICAL == CollisionWarning.LEVEL_CRITICAL
