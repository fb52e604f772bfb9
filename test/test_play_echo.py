"""`cyclist-state play` publishes a bag with its timing; `cyclist-state echo` shows level changes."""
import math
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from cyclist_state_ros import conversions
from cyclist_state_ros.core.types import CollisionWarning, LEVEL_CAUTION, LEVEL_CRITICAL, \
    LEVEL_NONE, LEVEL_WARNING
from cyclist_state_ros.data.bag import BagWriter
from cyclist_state_ros.nodes.common import array_to_image_msg

sys.path.insert(0, str(Path(__file__).resolve().parent / 'helpers'))
from ros_probe import RosProbe  # noqa: E402

CLI = [sys.executable, '-m', 'cyclist_state_ros.cli']
T0 = 1_418_000_000_000_000_000
LEVELS = [LEVEL_NONE, LEVEL_NONE, LEVEL_CAUTION, LEVEL_CAUTION, LEVEL_WARNING, LEVEL_WARNING,
          LEVEL_CRITICAL, LEVEL_CRITICAL, LEVEL_CRITICAL, LEVEL_WARNING]


def write_warning_bag(path: Path) -> None:
    with BagWriter(path) as bag:
        for i, level in enumerate(LEVELS):
            stamp = T0 + i * 100_000_000
            header = conversions.make_header(stamp, 'camera_optical')
            bag.write('/camera/image_raw', array_to_image_msg(
                np.full((32, 64, 3), i, np.uint8), header), stamp)
            ttc = 3.0 - 0.3 * i if level else math.inf
            warning = CollisionWarning('cyclist-1', level, 0.2 * level, ttc, 10.0 - i)
            bag.write('/cyclist/collision_warnings',
                      conversions.warnings_to_msg(conversions.base_header(header), [warning]),
                      stamp)


def test_echo_prints_one_line_per_level_change(tmp_path):
    bag = tmp_path / 'warnings_bag'
    write_warning_bag(bag)
    echo = subprocess.Popen(CLI + ['echo', '--duration', '60'], stdout=subprocess.PIPE,
                            text=True, env=os.environ.copy())
    echoed: list[str] = []

    def read_echo() -> None:
        for line in echo.stdout:
            echoed.append(line)

    reader = threading.Thread(target=read_echo, daemon=True)
    reader.start()
    try:
        play = subprocess.run(CLI + ['play', str(bag), '--rate', '4', '--wait-for',
                                     '/cyclist/collision_warnings'],
                              capture_output=True, text=True, timeout=60, env=os.environ.copy())
        assert play.returncode == 0, play.stderr
        assert 'played 20 messages' in play.stdout
        # play waited for the acknowledgements; the echo may still be printing the last line
        deadline = time.monotonic() + 10
        while len([line for line in echoed if 'cyclist-1' in line]) < 4 \
                and time.monotonic() < deadline:
            time.sleep(0.05)
    finally:
        echo.send_signal(signal.SIGINT)
        echo.wait(timeout=20)
        reader.join(timeout=5)
    out = ''.join(echoed)
    lines = [line for line in echoed if 'cyclist-1' in line]
    levels = [line.split()[2] for line in lines]
    assert levels == ['CAUTION', 'WARNING', 'CRITICAL', 'WARNING'], out
    assert 'TTC  2.4 s' in lines[0] and 'distance   8.0 m' in lines[0]
    assert echo.returncode == 0


def test_play_keeps_original_timing_scaled_by_rate(tmp_path):
    bag = tmp_path / 'timing_bag'
    write_warning_bag(bag)  # 10 frames, 0.9 s of bag time
    from sensor_msgs.msg import Image
    arrivals = []
    with RosProbe('timing_probe') as probe:
        # Send times (the publisher's source timestamps): the probe's own spin delays on a busy
        # machine would blur a span of receive times.
        probe.node.create_subscription(
            Image, '/camera/image_raw',
            lambda m, info: arrivals.append((info['source_timestamp'] * 1e-9, m.data[0])), 10)
        play = subprocess.Popen(CLI + ['play', str(bag), '--rate', '0.5', '--start', '0.2',
                                       '--wait-for', '/camera/image_raw'],
                                stdout=subprocess.PIPE, text=True, env=os.environ.copy())
        probe.spin_until(lambda: play.poll() is not None, 60)
        probe.spin_until(lambda: len(arrivals) >= 8, 5)
        assert play.wait(timeout=10) == 0
    # --start 0.2 skips frames 0 and 1; 0.7 s of bag time at half speed takes >= 1.4 s.
    assert [int(v) for _, v in arrivals] == list(range(2, 10))
    span = arrivals[-1][0] - arrivals[0][0]
    assert 1.3 <= span <= 4.0, span


PLAY_UNTIL_SHUTDOWN = """
import sys
import rclpy
from cyclist_state_ros.data.bag import BagReader
from cyclist_state_ros.nodes.bag_player import BagPlayer, PlayOptions
rclpy.init()
player = BagPlayer(BagReader(sys.argv[1]), PlayOptions(rate=100.0))
calls = []
def should_stop():
    calls.append(1)
    if len(calls) == 3:
        rclpy.shutdown()  # what rclpy's SIGINT handler does, here between check and publish
    return False
player.play(should_stop=should_stop)
print('published', player.published)
"""


def test_play_stops_quietly_when_ctrl_c_shuts_the_context_down_mid_publish(tmp_path):
    """Ctrl-C's context shutdown can land between the player's stop check and its publish
    (seen once in CI: `cyclist-state run` died with RCLError 'publisher's context is invalid'
    instead of stopping with 130). The failed publish must end the play, not the process."""
    bag = tmp_path / 'shutdown_bag'
    write_warning_bag(bag)  # 20 messages
    done = subprocess.run([sys.executable, '-c', PLAY_UNTIL_SHUTDOWN, str(bag)],
                          capture_output=True, text=True, timeout=60, env=os.environ.copy())
    assert done.returncode == 0, done.stderr
    published = int(done.stdout.split()[-1])
    assert 0 <= published < 20


def test_play_rejects_bad_input(tmp_path):
    missing = subprocess.run(CLI + ['play', str(tmp_path / 'nope')], capture_output=True,
                             text=True, timeout=60)
    assert missing.returncode == 2 and 'nope: bag not found' in missing.stderr
    empty = tmp_path / 'empty'
    empty.mkdir()
    res = subprocess.run(CLI + ['play', str(empty)], capture_output=True, text=True, timeout=60)
    assert res.returncode == 2 and 'not a rosbag2 folder' in res.stderr
    bag = tmp_path / 'b'
    write_warning_bag(bag)
    res = subprocess.run(CLI + ['play', str(bag), '--rate', '0'], capture_output=True, text=True,
                         timeout=60)
    assert res.returncode == 2 and '--rate must be > 0' in res.stderr
