"""The ellipse_fitter node over real DDS (its own process): image + wheel boxes matched by stamp ->
WheelEllipseArray with the image's header, overlay on request, bad inputs skipped and counted."""
import math
import os
import subprocess
import sys
from pathlib import Path

import cv2
from diagnostic_msgs.msg import DiagnosticArray
import numpy as np
import pytest
from rcl_interfaces.srv import DescribeParameters

from cyclist_state_msgs.msg import WheelEllipseArray, WheelDetectionArray
from cyclist_state_ros import conversions
from cyclist_state_ros.core.ellipse_metrics import ellipse_overlap
from cyclist_state_ros.core.ellipse_synth import render_wheel
from cyclist_state_ros.core.types import WheelDetection, WHEEL_FRONT, WHEEL_REAR
from cyclist_state_ros.nodes.common import array_to_image_msg, image_qos, result_qos

sys.path.insert(0, str(Path(__file__).resolve().parent / 'helpers'))
from ros_probe import RosProbe, reported_errors  # noqa: E402
from sensor_msgs.msg import Image  # noqa: E402

REPO = Path(__file__).resolve().parents[1]


def errors(diagnostics: list[DiagnosticArray], key: str) -> int:
    return reported_errors(diagnostics, 'ellipse_fitter', key)


def test_node_fits_matched_pairs_and_survives_bad_input():
    wheel = render_wheel(np.random.default_rng(5), size=90, axis_ratio=0.7, blur_px=0,
                         occluder=False)
    h, w = wheel.image.shape[:2]
    node = subprocess.Popen(
        [sys.executable, '-m', 'cyclist_state_ros.nodes.ellipse_fitter', '--ros-args',
         '--params-file', str(REPO / 'config' / 'ellipse_fitter.param.yaml'),
         '-p', 'image_reliability:=reliable', '-p', 'debug_image:=true'],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=os.environ.copy())
    received: list[WheelEllipseArray] = []
    overlays: list[Image] = []
    diagnostics: list[DiagnosticArray] = []
    try:
        with RosProbe('ellipse_node_probe') as probe:
            n = probe.node
            image_pub = n.create_publisher(Image, '/camera/image_raw', image_qos('reliable'))
            wheels_pub = n.create_publisher(WheelDetectionArray, '/cyclist/wheels', result_qos())
            sub = n.create_subscription(WheelEllipseArray, '/cyclist/ellipses', received.append,
                                        result_qos())
            n.create_subscription(Image, '/ellipse_fitter/debug_image', overlays.append, 2)
            n.create_subscription(DiagnosticArray, '/diagnostics', diagnostics.append, 10)
            alive = lambda: node.poll() is None or pytest.fail(  # noqa: E731
                f'node exited: {node.stdout.read()}')
            assert probe.spin_until(lambda: image_pub.get_subscription_count() > 0
                                    and wheels_pub.get_subscription_count() > 0
                                    and sub.get_publisher_count() > 0, 60, check=alive), \
                'ellipse_fitter never matched the probe'

            # Parameters are declared with their ranges.
            client = n.create_client(DescribeParameters, '/ellipse_fitter/describe_parameters')
            assert client.wait_for_service(timeout_sec=20)
            future = client.call_async(DescribeParameters.Request(
                names=['fit.min_support', 'fit.work_size', 'slop_s']))
            assert probe.spin_until(future.done, 20)
            support, work, slop = future.result().descriptors
            assert (support.floating_point_range[0].from_value,
                    support.floating_point_range[0].to_value) == (0.05, 1.0)
            assert (work.integer_range[0].from_value, work.integer_range[0].to_value) == (32, 512)
            assert slop.floating_point_range[0].to_value == 1.0

            boxes = [WheelDetection(*wheel.box, score=0.9, wheel=WHEEL_REAR, cyclist_index=4),
                     WheelDetection(w + 10, 0, w + 60, 40, 0.5),        # outside the image
                     WheelDetection(30, 30, 31, 31, 0.5),               # 1 x 1
                     WheelDetection(60, 60, 20, 20, 0.5)]               # x_max < x_min
            inputs = [('bgr8', wheel.image), ('rgb8', wheel.image[:, :, ::-1]),
                      ('mono8', cv2.cvtColor(wheel.image, cv2.COLOR_BGR2GRAY))]
            for i, (encoding, image) in enumerate(inputs):
                header = conversions.make_header(1_000_000_000 * (i + 1) + 17, 'camera_optical')
                # Detections first for one frame, the image first for the others: both pair.
                if i == 1:
                    wheels_pub.publish(conversions.detections_to_msg(header, w, h, boxes))
                    image_pub.publish(array_to_image_msg(image, header, encoding))
                else:
                    image_pub.publish(array_to_image_msg(image, header, encoding))
                    wheels_pub.publish(conversions.detections_to_msg(header, w, h, boxes))
                assert probe.spin_until(lambda: len(received) == i + 1, 30, check=alive), \
                    f'no ellipses for the {encoding} frame'
                out = received[-1]
                assert out.header.stamp == header.stamp
                assert out.header.frame_id == header.frame_id
                fitted = conversions.msg_to_ellipses(out)
                assert len(fitted) == 1
                assert fitted[0].detection_index == 0 and fitted[0].wheel == WHEEL_REAR
                assert fitted[0].cyclist_index == 4  # the detector's grouping, for pairing
                assert ellipse_overlap(fitted[0].ellipse, wheel.ellipse) >= 0.8
            assert probe.spin_until(lambda: len(overlays) >= 3, 20)
            assert overlays[-1].header.stamp == received[-1].header.stamp
            assert (overlays[-1].width, overlays[-1].height) == (w, h)

            # A truncated image with its boxes: skipped and counted; a lone detection array
            # (no image with its stamp) gives nothing; the node keeps going.
            bad_header = conversions.make_header(9_000_000_000, 'camera_optical')
            bad = array_to_image_msg(wheel.image, bad_header)
            bad.data = bad.data[:100]
            image_pub.publish(bad)
            wheels_pub.publish(conversions.detections_to_msg(bad_header, w, h, boxes))
            lone = conversions.make_header(9_500_000_000, 'camera_optical')
            wheels_pub.publish(conversions.detections_to_msg(lone, w, h, boxes))
            assert probe.spin_until(lambda: errors(diagnostics, 'bad_image') >= 1, 20,
                                    check=alive), 'bad image not reported'
            assert errors(diagnostics, 'bad_box') >= 3        # the inverted box, each frame
            good = conversions.make_header(10_000_000_000, 'camera_optical')
            image_pub.publish(array_to_image_msg(wheel.image, good))
            wheels_pub.publish(conversions.detections_to_msg(good, w, h, boxes[:1]))
            assert probe.spin_until(lambda: len(received) == 4, 30, check=alive)
            assert received[-1].header.stamp == good.stamp

            # A thin box nothing fits in (an edge-on wheel on a blank image): its inscribed
            # ellipse, flagged by support 0 and a NaN residual.
            thin = conversions.make_header(11_000_000_000, 'camera_optical')
            image_pub.publish(array_to_image_msg(np.full_like(wheel.image, 128), thin))
            wheels_pub.publish(conversions.detections_to_msg(
                thin, w, h, [WheelDetection(20, 10, 30, 60, 0.7, wheel=WHEEL_FRONT)]))
            assert probe.spin_until(lambda: len(received) == 5, 30, check=alive)
            boxed = conversions.msg_to_ellipses(received[-1])
            assert len(boxed) == 1 and boxed[0].from_box and math.isnan(boxed[0].residual)
            assert (boxed[0].ellipse.semi_major, boxed[0].ellipse.semi_minor) == (25.0, 5.0)
            assert boxed[0].wheel == WHEEL_FRONT
            assert node.poll() is None
    finally:
        node.terminate()
        node.communicate(timeout=20)
