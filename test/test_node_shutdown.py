"""How a node process ends: a publish racing the shutdown is the shutdown, and a teardown that
hangs still ends the process (no node outlives its launcher). Each case in its own process."""
import subprocess
import sys
import time

RACE = '''
import rclpy
from std_msgs.msg import String
from cyclist_state_ros.nodes.common import node_session
with node_session(lambda: rclpy.create_node('shutdown_race')) as node:
    publisher = node.create_publisher(String, 'shutdown_race', 1)
    rclpy.shutdown()  # as SIGTERM does while a callback is running
    publisher.publish(String(data='late'))  # that callback's publish
    raise SystemExit('not reached: the publish raises')
print('clean exit')
'''

HANG = '''
import time
from cyclist_state_ros.nodes.common import _exit_if_shutdown_hangs
_exit_if_shutdown_hangs(0.3)
time.sleep(30)  # a teardown that never returns
'''


def _run(code: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                          timeout=60)


def test_a_publish_after_the_context_shut_down_ends_the_node_cleanly():
    done = _run(RACE)
    assert done.returncode == 0, done.stderr
    assert 'clean exit' in done.stdout
    assert 'Traceback' not in done.stderr


def test_a_shutdown_that_hangs_still_ends_the_process():
    start = time.monotonic()
    done = _run(HANG)
    assert done.returncode == 1
    assert 'shutdown did not finish within' in done.stderr
    # The stack of the thread that hung, for whoever reads the node's log.
    assert 'File "<string>", line 5 in <module>' in done.stderr  # HANG's time.sleep(30)
    assert time.monotonic() - start < 20
