"""The debug_overlay node over real DDS (its own process): every stage's output joined by the
image stamp -> /cyclist/debug_image with that header; bad inputs skipped and counted."""
import os
import subprocess
import sys
from pathlib import Path

from diagnostic_msgs.msg import DiagnosticArray
import numpy as np
import pytest
from rcl_interfaces.srv import DescribeParameters
from sensor_msgs.msg import CameraInfo, Image

from cyclist_state_msgs.msg import (CollisionWarningArray, CyclistStateArray, WheelDetectionArray,
                                    WheelEllipseArray)
from cyclist_state_ros import conversions
from cyclist_state_ros.core.camera import tdcb_default_camera
from cyclist_state_ros.core.overlay import LEVEL_COLORS
from cyclist_state_ros.core.types import LEVEL_CRITICAL, CollisionWarning, CyclistState
from cyclist_state_ros.nodes.common import array_to_image_msg, image_qos, result_qos

sys.path.insert(0, str(Path(__file__).resolve().parent / 'helpers'))
from ros_probe import RosProbe, reported_errors  # noqa: E402

REPO = Path(__file__).resolve().parents[1]


def test_overlay_node_joins_by_stamp_draws_and_survives_bad_input():
    node = subprocess.Popen(
        [sys.executable, '-m', 'cyclist_state_ros.nodes.debug_overlay', '--ros-args',
         '--params-file', str(REPO / 'config' / 'collision_predictor.param.yaml'),
         '--params-file', str(REPO / 'config' / 'debug_overlay.param.yaml'),
         '-p', 'image_reliability:=reliable'],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=os.environ.copy())
    camera = tdcb_default_camera(256, 128)
    overlays: list[Image] = []
    diagnostics: list[DiagnosticArray] = []
    try:
        with RosProbe('overlay_node_probe') as probe:
            n = probe.node
            pubs = {
                'image': n.create_publisher(Image, '/camera/image_raw', image_qos('reliable')),
                'info': n.create_publisher(CameraInfo, '/camera/camera_info', result_qos()),
                'wheels': n.create_publisher(WheelDetectionArray, '/cyclist/wheels',
                                             result_qos()),
                'ellipses': n.create_publisher(WheelEllipseArray, '/cyclist/ellipses',
                                               result_qos()),
                'states': n.create_publisher(CyclistStateArray, '/cyclist/states', result_qos()),
                'warnings': n.create_publisher(CollisionWarningArray,
                                               '/cyclist/collision_warnings', result_qos())}
            sub = n.create_subscription(Image, '/cyclist/debug_image', overlays.append,
                                        image_qos('reliable'))
            n.create_subscription(DiagnosticArray, '/diagnostics', diagnostics.append, 10)
            alive = lambda: node.poll() is None or pytest.fail(  # noqa: E731
                f'node exited: {node.stdout.read()}')
            assert probe.spin_until(lambda: all(p.get_subscription_count() > 0
                                                for p in pubs.values())
                                    and sub.get_publisher_count() > 0, 60, check=alive), \
                'debug_overlay never matched the probe'

            client = n.create_client(DescribeParameters, '/debug_overlay/describe_parameters')
            assert client.wait_for_service(timeout_sec=20)
            future = client.call_async(DescribeParameters.Request(names=['camera.z']))
            assert probe.spin_until(future.done, 20)
            z_range = future.result().descriptors[0].floating_point_range[0]
            assert (z_range.from_value, z_range.to_value) == (0.2, 5.0)

            def publish_frame(stamp_ns: int, image_msg: Image) -> None:
                header = conversions.make_header(stamp_ns, 'camera_optical')
                image_msg.header = header
                base = conversions.base_header(header)
                state = CyclistState('cyclist_3', 8.0, 2.0, 0.0, -2.0, -1.57, 2.0)
                path = np.array([[8.0, 2.0 - 0.2 * k] for k in range(20)])
                warning = CollisionWarning('cyclist_3', LEVEL_CRITICAL, 0.95, 0.8, 8.2, path)
                # Results before the image for this frame: the join does not care about order.
                pubs['warnings'].publish(conversions.warnings_to_msg(base, [warning]))
                pubs['states'].publish(conversions.states_to_msg(base, [state]))
                pubs['ellipses'].publish(conversions.ellipses_to_msg(header, []))
                pubs['wheels'].publish(conversions.detections_to_msg(header, 256, 128, []))
                pubs['image'].publish(image_msg)

            pubs['info'].publish(conversions.camera_to_camera_info(
                camera, conversions.make_header(0, 'camera_optical')))
            bad = array_to_image_msg(np.zeros((128, 256, 3), np.uint8),
                                     conversions.make_header(0, 'camera_optical'))
            bad.encoding = 'yuv422'
            publish_frame(1_000_000_000, bad)
            assert probe.spin_until(
                lambda: reported_errors(diagnostics, 'debug_overlay', 'bad_image') >= 1, 20,
                check=alive), 'bad image not reported'
            good = array_to_image_msg(np.full((128, 256), 90, np.uint8),
                                      conversions.make_header(0, 'camera_optical'), 'mono8')
            publish_frame(2_000_000_000, good)
            assert probe.spin_until(lambda: len(overlays) == 1, 30, check=alive)
            out = overlays[0]
            assert conversions.stamp_to_ns(out.header.stamp) == 2_000_000_000
            assert (out.width, out.height, out.encoding) == (256, 128, 'bgr8')
            pixels = np.frombuffer(out.data, np.uint8).reshape(128, 256, 3)
            assert (pixels[0] == LEVEL_COLORS[LEVEL_CRITICAL]).all(), 'no CRITICAL border'
            assert (pixels[64, 128] == 90).all(), 'the image itself is not under the overlay'
            assert node.poll() is None
    finally:
        node.terminate()
        try:
            node.communicate(timeout=20)
        except subprocess.TimeoutExpired:
            node.kill()
            node.communicate()
