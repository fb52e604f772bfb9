"""Shutdown stress: how often nodes stopped together, or one at a time, fail to exit cleanly.

  .venv/bin/python test/bench/shutdown_stress.py [--iterations 100] [--subscribers 6]

Each iteration starts a small graph over the shared-memory profile (one node publishing 2048x1024
bgr8 images at 20 Hz, --subscribers nodes each taking them and republishing, with a dozen more
small endpoints each, and one sink), lets it run 4-5 s, and stops it, alternately with SIGINT to
every process at once (as `ros2 launch` and graph.NodeGraph.stop do) and one process at a time
in reverse start order. It prints each unclean exit and a count per way.
Every node is run_node's (nodes/common.py): a teardown hung for 5 s exits 1 with 'Timeout' and
the stacks in its log. Uses ROS_DOMAIN_ID 93 and localhost discovery; the machine's load matters
(a Fast DDS race), so say what else ran.
"""
from __future__ import annotations

import argparse
import os
from pathlib import Path
import random
import signal
import subprocess
import sys
import tempfile
import time

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))
from cyclist_state_ros.graph import (  # noqa: E402
    NodeProcess, graph_environment, remove_stale_shared_memory)

NODE = '''
import sys
import numpy as np
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import Image
from std_msgs.msg import Header
from cyclist_state_ros.nodes.common import run_node

role, n_subscribers = sys.argv[1], int(sys.argv[2])
RELIABLE = QoSProfile(depth=5, reliability=ReliabilityPolicy.RELIABLE,
                      history=HistoryPolicy.KEEP_LAST)


class Camera(Node):
    def __init__(self):
        super().__init__('stress_camera')
        self.pub = self.create_publisher(Image, '/stress/image', RELIABLE)
        self.data = np.random.default_rng(0).integers(0, 255, 2048 * 1024 * 3,
                                                      dtype=np.uint8).tobytes()
        self.create_timer(0.05, self.publish_image)

    def publish_image(self):
        msg = Image(height=1024, width=2048, encoding='bgr8', step=2048 * 3, data=self.data)
        msg.header.stamp = self.get_clock().now().to_msg()
        self.pub.publish(msg)


class Stage(Node):
    def __init__(self):
        super().__init__(f'stress_{role}')
        self.out = self.create_publisher(Header, f'/stress/{role}', 10)
        self.out_image = self.create_publisher(Image, f'/stress/{role}_image', RELIABLE)
        self.create_subscription(Image, '/stress/image', self.forward, RELIABLE)
        # Many endpoints: their removal at teardown is the discovery traffic that matters.
        for i in range(n_subscribers):
            self.create_subscription(Header, f'/stress/stage_{i}', lambda m: None, 10)
            self.create_publisher(Header, f'/stress/{role}_extra_{i}', 10)
            self.create_subscription(Header, f'/stress/stage_{i}_extra_{i}', lambda m: None, 10)

    def forward(self, msg):
        self.out.publish(msg.header)
        self.out_image.publish(msg)


class Sink(Node):
    def __init__(self):
        super().__init__('stress_sink')
        for i in range(n_subscribers):
            self.create_subscription(Header, f'/stress/stage_{i}', lambda m: None, 10)
            self.create_subscription(Image, f'/stress/stage_{i}_image', lambda m: None, RELIABLE)


run_node({'camera': Camera, 'sink': Sink}.get(role, Stage))
'''


def run_iteration(roles: list[str], n_subscribers: int, together: bool, env: dict[str, str],
                  log_dir: Path) -> dict[str, tuple[object, bool, str]]:
    """Start, run, stop; (exit code, whether its shutdown guard ended it, log) of each process
    that did not exit 0."""
    procs = {}
    for role in roles:
        with open(log_dir / f'{role}.log', 'wb') as log:
            procs[role] = subprocess.Popen([sys.executable, '-c', NODE, role, str(n_subscribers)],
                                           env=env, stdout=log, stderr=subprocess.STDOUT,
                                           start_new_session=True)
    time.sleep(random.uniform(4.0, 5.0))
    order = list(reversed(roles))
    if together:
        for role in order:
            procs[role].send_signal(signal.SIGINT)
    failed = {}
    for role in order:
        if not together:
            procs[role].send_signal(signal.SIGINT)
        try:
            code: object = procs[role].wait(timeout=20)
        except subprocess.TimeoutExpired:
            procs[role].kill()
            procs[role].wait()
            code = 'killed at 20 s'
        if code != 0:
            node = NodeProcess(role, procs[role], log_dir / f'{role}.log')
            failed[role] = (code, node.ended_by_its_shutdown_guard(),
                            node.log_path.read_text(errors='replace'))
    remove_stale_shared_memory()
    return failed


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--iterations', type=int, default=100, help='per way of stopping')
    parser.add_argument('--subscribers', type=int, default=6, help='image-taking nodes')
    args = parser.parse_args()
    env = graph_environment()
    env['ROS_DOMAIN_ID'] = '93'
    env['PYTHONPATH'] = str(ROOT) + os.pathsep + env.get('PYTHONPATH', '')
    roles = ['camera'] + [f'stage_{i}' for i in range(args.subscribers)] + ['sink']
    unclean = {True: 0, False: 0}
    print(f'load average {os.getloadavg()[0]:.2f}', flush=True)
    try:
        with tempfile.TemporaryDirectory() as tmp:
            for it in range(2 * args.iterations):
                together = it % 2 == 0
                failed = run_iteration(roles, args.subscribers, together, env, Path(tmp))
                unclean[together] += bool(failed)
                for role, (code, hung, log) in failed.items():
                    print(f'{it:4d} {"together" if together else "one at a time"}: {role} exit '
                          f'{code}{" (teardown hung)" if hung else ""}; log tail:\n'
                          + '\n'.join(log.splitlines()[-12:]), flush=True)
    except KeyboardInterrupt:
        print('interrupted', flush=True)
    for together in (True, False):
        print(f'stopped {"together" if together else "one at a time"}: {unclean[together]} '
              f'iterations with an unclean exit', flush=True)
    print(f'load average {os.getloadavg()[0]:.2f}')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
