"""Child process: publish every sample message on /msgtest/<Type> until each has been acknowledged.

Run as `python publish_samples.py`; exits 0 after the parent has subscribed to every topic and the
samples have been sent for a while, 1 when no subscriber appears within the timeout.
"""
import sys
import time
from pathlib import Path

import rclpy
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

sys.path.insert(0, str(Path(__file__).resolve().parent))
from message_samples import sample_messages  # noqa: E402


def main() -> int:
    rclpy.init()
    node = rclpy.create_node('message_sample_publisher')
    qos = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
    samples = sample_messages()
    pubs = {name: node.create_publisher(type(msg), f'/msgtest/{name}', qos)
            for name, msg in samples.items()}
    deadline = time.monotonic() + 30.0
    while any(p.get_subscription_count() == 0 for p in pubs.values()):
        if time.monotonic() > deadline:
            print('no subscriber matched', file=sys.stderr)
            return 1
        rclpy.spin_once(node, timeout_sec=0.05)
    for name, pub in pubs.items():
        pub.publish(samples[name])
    # Transient-local keeps the last sample for the subscriber; stay until the parent stops us.
    try:
        while time.monotonic() < deadline:
            rclpy.spin_once(node, timeout_sec=0.1)
    except KeyboardInterrupt:
        pass
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
