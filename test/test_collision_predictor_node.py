"""The collision_predictor node over real DDS: ellipses + CameraInfo + odometry in, states and
warnings out with the ellipse array's stamp in base_link; missing CameraInfo, NaN ellipses and time
going backwards handled and said."""
import math
import os
import subprocess
import sys
import threading
from pathlib import Path

import pytest

from cyclist_state_msgs.msg import CollisionWarningArray, CyclistStateArray, WheelEllipseArray
from cyclist_state_ros import conversions
from cyclist_state_ros.core.types import Ellipse, LEVEL_WARNING, WheelEllipse
from cyclist_state_ros.nodes.common import result_qos
from nav_msgs.msg import Odometry
from sensor_msgs.msg import CameraInfo

sys.path.insert(0, str(Path(__file__).resolve().parent / 'helpers'))
from collision_sim import crossing_collision  # noqa: E402
from ros_probe import RosProbe  # noqa: E402

T0_NS = 1_700_000_000 * 1_000_000_000


def stamp_ns(t: float) -> int:
    return T0_NS + round(t * 1e9)


def test_node_tracks_warns_and_handles_bad_input():
    scene = crossing_collision(noise_px=1.0, seed=2)
    node = subprocess.Popen(
        [sys.executable, '-m', 'cyclist_state_ros.nodes.collision_predictor', '--ros-args',
         '--params-file', str(Path(__file__).resolve().parents[1] / 'config'
                              / 'collision_predictor.param.yaml')],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
        env={**os.environ, 'RCUTILS_LOGGING_BUFFERED_STREAM': '0', 'PYTHONUNBUFFERED': '1'})
    log: list[str] = []
    reader = threading.Thread(target=lambda: log.extend(iter(node.stdout.readline, '')),
                              daemon=True)
    reader.start()
    states: list[CyclistStateArray] = []
    warnings: list[CollisionWarningArray] = []
    try:
        with RosProbe('collision_node_probe') as probe:
            qos = result_qos()
            ell_pub = probe.node.create_publisher(WheelEllipseArray, '/cyclist/ellipses', qos)
            info_pub = probe.node.create_publisher(CameraInfo, '/camera/camera_info', qos)
            odo_pub = probe.node.create_publisher(Odometry, '/vehicle/odometry', qos)
            subs = [probe.node.create_subscription(CyclistStateArray, '/cyclist/states',
                                                   states.append, qos),
                    probe.node.create_subscription(CollisionWarningArray,
                                                   '/cyclist/collision_warnings',
                                                   warnings.append, qos)]
            alive = lambda: node.poll() is None or pytest.fail(  # noqa: E731
                f'node exited: {"".join(log)}')
            assert probe.spin_until(
                lambda: all(p.get_subscription_count() > 0 for p in (ell_pub, info_pub, odo_pub))
                and all(s.get_publisher_count() > 0 for s in subs), 60, check=alive), \
                'collision_predictor never matched the probe'

            def publish(t: float, ellipses: list[Ellipse], labels, info: bool = True) -> None:
                header = conversions.make_header(stamp_ns(t), conversions.CAMERA_FRAME)
                odo_pub.publish(conversions.ego_motion_to_odometry(header, scene.ego_speed, 0.0))
                if info:
                    info_pub.publish(conversions.camera_to_camera_info(scene.camera, header))
                ell_pub.publish(conversions.ellipses_to_msg(
                    header, [WheelEllipse(e, 1.0, 0.0, i, int(lab), cyclist_index=0)
                             for i, (e, lab) in enumerate(zip(ellipses, labels))]))

            # No CameraInfo yet: dropped (the node says so). Then every frame with its info.
            first = scene.frames[0]
            publish(first.time - 0.05, first.frame.ellipses, first.frame.labels, info=False)
            assert probe.spin_until(lambda: 'waiting for CameraInfo' in ''.join(log), 20,
                                    check=alive), 'no word about the missing CameraInfo'
            for k, f in enumerate(scene.frames):
                ellipses, labels = list(f.frame.ellipses), list(f.frame.labels)
                if k == 12:  # a NaN ellipse beside the real ones
                    ellipses.append(Ellipse(math.nan, 10.0, 5.0, 3.0, 0.0))
                    labels.append(0)
                n_before = len(warnings)
                publish(f.time, ellipses, labels)
                assert probe.spin_until(lambda: len(warnings) > n_before
                                        and len(states) == len(warnings), 20, check=alive), \
                    f'no output for frame {k}'
            # Time going backwards: tracks restart.
            back = scene.frames[20]
            publish(back.time - 3.0, back.frame.ellipses, back.frame.labels)
            assert probe.spin_until(lambda: len(warnings) == len(scene.frames) + 1, 20,
                                    check=alive)
            assert node.poll() is None
    finally:
        node.terminate()
        node.wait(timeout=20)
        reader.join(timeout=5)
    out = ''.join(log)
    assert 'non-finite' in out and 'backwards' in out
    expected = [stamp_ns(f.time) for f in scene.frames] + [stamp_ns(scene.frames[20].time - 3.0)]
    for msgs in (states, warnings):
        assert [conversions.stamp_to_ns(m.header.stamp) for m in msgs] == expected
        assert all(m.header.frame_id == 'base_link' for m in msgs)
    ids = {s.id for m in states[:-1] for s in m.states}
    assert len(ids) == 1, ids
    t_warn = next(f.time for f, m in zip(scene.frames, warnings) if m.max_level >= LEVEL_WARNING)
    assert scene.collision_time - t_warn >= 1.0
    assert states[-1].states == []  # reset: the restarted track is not confirmed yet
    w = next(w for m in warnings for w in m.warnings if w.level >= LEVEL_WARNING)
    assert len(w.predicted_path) == 31 and 0 <= w.probability <= 1
