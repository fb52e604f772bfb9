"""Faults in the running graph: bad images, QoS mismatches, a node killed and restarted."""
import re
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import Image

from cyclist_state_msgs.msg import WheelDetectionArray, WheelEllipseArray
from cyclist_state_ros import conversions
from cyclist_state_ros.graph import NodeGraph
from cyclist_state_ros.nodes.common import array_to_image_msg

sys.path.insert(0, str(Path(__file__).resolve().parent / 'helpers'))
from ros_probe import RosProbe  # noqa: E402

RELIABLE = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)


def frame(i: int, width: int = 512, height: int = 256) -> Image:
    rng = np.random.default_rng(i)
    image = rng.integers(0, 255, (height, width, 3), dtype=np.uint8)
    return array_to_image_msg(image, conversions.make_header(10**18 + i * 10**8, 'camera_optical'))


def corrupted_images() -> dict[str, Image]:
    wrong_step = frame(1)
    wrong_step.step = 100
    unknown = frame(2)
    unknown.encoding = '16UC1'
    short = frame(3)
    short.data = bytes(short.data[: len(short.data) // 2])
    return {'wrong step': wrong_step, 'unknown encoding': unknown, 'short data': short}


def test_corrupted_images_are_counted_and_skipped(tmp_path):
    with NodeGraph(tmp_path / 'logs') as graph, RosProbe('fault_probe') as probe:
        graph.start(('wheel_detector',))
        pub = probe.node.create_publisher(Image, '/camera/image_raw', RELIABLE)
        wheels = []
        diagnostics = []
        probe.node.create_subscription(WheelDetectionArray, '/cyclist/wheels', wheels.append,
                                       RELIABLE)
        probe.node.create_subscription(DiagnosticArray, '/diagnostics', diagnostics.append, 10)
        assert probe.spin_until(lambda: pub.get_subscription_count() >= 1, 60)
        # Good frames until one comes back: both directions are matched from then on.
        i = 10
        while not wheels:
            pub.publish(frame(i))
            i += 1
            assert i < 400, 'no detections came back'
            probe.spin_until(lambda: bool(wheels), 0.2)
        # Each bad image followed by a good one: the subscription keeps only 2 (sensor-data QoS),
        # so a burst would be dropped by DDS before the node could count it.
        for k, msg in enumerate(corrupted_images().values()):
            pub.publish(msg)
            good = frame(1000 + k)
            pub.publish(good)
            assert probe.spin_until(lambda: wheels[-1].header.stamp == good.header.stamp, 60)
        assert all(w.header.stamp != bad.header.stamp for w in wheels
                   for bad in corrupted_images().values())
        def errors_reported() -> bool:
            for array in diagnostics:
                for status in array.status:
                    values = {kv.key: kv.value for kv in status.values}
                    if status.name.startswith('wheel_detector') and values.get('errors') == '3':
                        return status.level == DiagnosticStatus.WARN
            return False
        assert probe.spin_until(errors_reported, 10)
        assert all(n.alive for n in graph.nodes.values())
    # The warning names the problem; it is throttled, so the later two are only counted.
    log = (tmp_path / 'logs' / 'wheel_detector.log').read_text()
    assert 'image step 100 < width*channels 1536 for bgr8 512x256 (skipped; 1 so far)' in log


def test_best_effort_camera_against_reliable_subscriber_is_reported(tmp_path):
    graph = NodeGraph(tmp_path / 'logs',
                      node_args={'wheel_detector': ['-p', 'image_reliability:=reliable']})
    with graph, RosProbe('qos_probe') as probe:
        graph.start(('wheel_detector',))
        best_effort = QoSProfile(depth=2, reliability=ReliabilityPolicy.BEST_EFFORT)
        probe.node.create_publisher(Image, '/camera/image_raw', best_effort)
        log = tmp_path / 'logs' / 'wheel_detector.log'
        assert probe.spin_until(lambda: log.is_file() and 'QoS incompatible' in log.read_text(),
                                60)
    text = log.read_text()
    assert "'/camera/image_raw'" in text and 'RELIABILITY' in text


def shared_memory_ports(pid: int) -> set[str]:
    """The Fast DDS shared-memory ports a process has mapped (its own and its peers')."""
    maps = Path(f'/proc/{pid}/maps').read_text()
    return set(re.findall(r'/dev/shm/(fastrtps_port\d+)\n', maps))


def test_killed_node_rejoins_and_output_resumes(tmp_path):
    with NodeGraph(tmp_path / 'logs') as graph, RosProbe('restart_probe') as probe:
        graph.start(('wheel_detector', 'ellipse_fitter'))
        pub = probe.node.create_publisher(Image, '/camera/image_raw', RELIABLE)
        ellipses = []
        ellipse_sub = probe.node.create_subscription(
            WheelEllipseArray, '/cyclist/ellipses', lambda m: ellipses.append(time.monotonic()),
            RELIABLE)
        assert probe.spin_until(lambda: pub.get_subscription_count() >= 2, 60)
        i = 0

        def publish_until(condition, timeout) -> bool:
            nonlocal i
            deadline = time.monotonic() + timeout
            while time.monotonic() < deadline:
                pub.publish(frame(i))
                i += 1
                if probe.spin_until(condition, 0.1):
                    return True
            return False

        assert publish_until(lambda: len(ellipses) >= 3, 60)
        dead_ports = shared_memory_ports(graph.nodes['ellipse_fitter'].process.pid)
        graph.kill_node('ellipse_fitter')
        assert probe.spin_until(lambda: pub.get_subscription_count() == 1, 30)
        before = len(ellipses)
        restarted = graph.start_node('ellipse_fitter')
        # Rejoined: its image and wheel subscriptions are both visible in the graph again.
        assert probe.spin_until(lambda: pub.get_subscription_count() >= 2
                                and probe.node.count_subscribers('/cyclist/wheels') >= 1, 60)
        # On ports of its own: its peers still map the dead process's (see restart_profile).
        assert shared_memory_ports(restarted.process.pid) - dead_ports
        rejoined = time.monotonic()
        assert publish_until(lambda: len(ellipses) > before, 30), (
            f'no ellipses from the restarted node; ellipse publishers matched: '
            f'{ellipse_sub.get_publisher_count()}\nellipse_fitter log:\n{restarted.log_tail()}'
            f'\nwheel_detector log:\n{graph.nodes["wheel_detector"].log_tail()}')
        resumed_after = ellipses[before] - rejoined
        print(f'ellipse output resumed {resumed_after:.2f} s after the restarted node matched')
        # Prompt, not a timeout of some later retry: typically 0.1-0.2 s, 1.1 s seen on a loaded
        # machine (how fast is the benchmark's business; this is about whether).
        assert resumed_after < 5.0
        assert graph.nodes['wheel_detector'].alive
