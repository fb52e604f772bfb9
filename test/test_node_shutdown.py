"""How a node process ends: a publish racing the shutdown is the shutdown, and a teardown that
hangs still ends the process (no node outlives its launcher). Each case in its own process."""
import signal
import subprocess
import sys
import time

from cyclist_state_ros.graph import NodeGraph, NodeProcess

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
import ctypes
from cyclist_state_ros.nodes.common import _exit_if_shutdown_hangs
_exit_if_shutdown_hangs(0.3)
# A teardown that never returns and holds the GIL, as a blocked call into a C extension can
# (PyDLL does not release it): no Python thread could end this process.
ctypes.PyDLL(None).sleep(30)
'''

# Ctrl-C while the node is still being made (a slow start: loading a model, say).
EARLY = '''
import os, signal, time
from rclpy.node import Node
from cyclist_state_ros.nodes.common import run_node

class SlowStart(Node):
    def __init__(self):
        super().__init__('slow_start')
        os.kill(os.getpid(), signal.SIGINT)
        time.sleep(30)

raise SystemExit(run_node(SlowStart))
'''

# A callback in which a Ctrl-C lands where pybind11 turns it into a RuntimeError (rclpy converting
# a message to Python does); with INTERRUPT 0, the same error and no Ctrl-C.
CONVERSION = '''
import os, signal, sys, time
from rclpy.node import Node
from cyclist_state_ros.nodes.common import run_node
INTERRUPT = bool(int(sys.argv[1]))

class Converting(Node):
    def __init__(self):
        super().__init__('converting')
        self.create_timer(0.05, self.convert)

    def convert(self):
        try:
            if INTERRUPT:
                os.kill(os.getpid(), signal.SIGINT)  # its KeyboardInterrupt is raised here
            time.sleep(0.1)
        except KeyboardInterrupt:
            pass
        raise RuntimeError('Unable to convert call argument 0 to Python object')

raise SystemExit(run_node(Converting))
'''

# A node whose callback ignores Ctrl-C: its spin never returns.
DEAF = '''
import time
from rclpy.node import Node
from cyclist_state_ros.nodes.common import run_node

class DeafNode(Node):
    def __init__(self):
        super().__init__('deaf_node')
        self.create_timer(0.05, self.ignore_interrupts)

    def ignore_interrupts(self):
        print('spinning', flush=True)
        while True:
            try:
                time.sleep(0.1)
            except KeyboardInterrupt:
                pass

run_node(DeafNode)
'''


def _run(code: str, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, '-c', code, *args], capture_output=True, text=True,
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
    # The stack of the thread that hung, for whoever reads the node's log.
    assert 'Timeout (0:00:00.300000)!' in done.stderr
    assert 'File "<string>", line 7 in <module>' in done.stderr  # HANG's sleep(30)
    assert time.monotonic() - start < 20


def test_ctrl_c_while_the_node_is_being_made_ends_the_process_cleanly(monkeypatch):
    monkeypatch.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    monkeypatch.setenv('ROS_DOMAIN_ID', '87')
    done = _run(EARLY)
    assert done.returncode == 0, done.stderr
    assert 'Traceback' not in done.stderr


def test_an_error_a_ctrl_c_caused_in_a_callback_ends_the_node_cleanly_and_only_that(
        monkeypatch):
    monkeypatch.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    monkeypatch.setenv('ROS_DOMAIN_ID', '87')
    done = _run(CONVERSION, '1')
    assert done.returncode == 0, done.stderr
    assert 'Traceback' not in done.stderr
    failed = _run(CONVERSION, '0')                 # no Ctrl-C: a failure of the node
    assert failed.returncode != 0
    assert 'RuntimeError: Unable to convert' in failed.stderr


def test_a_node_that_ignores_sigint_leaves_its_stack_in_its_log_when_the_launcher_kills_it(
        tmp_path, monkeypatch):
    monkeypatch.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    monkeypatch.setenv('ROS_DOMAIN_ID', '87')
    log_path = tmp_path / 'deaf_node.log'
    with open(log_path, 'wb') as log:
        proc = subprocess.Popen([sys.executable, '-c', DEAF], stdout=log,
                                stderr=subprocess.STDOUT, start_new_session=True)
    graph = NodeGraph(log_dir=tmp_path, nodes={'deaf_node': NodeProcess('deaf_node', proc, log_path)})
    try:
        deadline = time.monotonic() + 60
        while 'spinning' not in log_path.read_text() and time.monotonic() < deadline:
            assert proc.poll() is None, log_path.read_text()
            time.sleep(0.05)
        codes = graph.stop(timeout=1.0)
    finally:
        proc.kill()
    log = log_path.read_text()
    assert codes == {'deaf_node': -signal.SIGKILL}, log
    assert 'most recent call first' in log
    assert 'in ignore_interrupts' in log, log


def test_the_launcher_tells_a_teardown_its_guard_ended_from_a_failure(tmp_path):
    # cyclist-state run warns, and does not fail, for a node that hung in its DDS teardown
    # after its work (a Fast DDS 2.14 deadlock) and was ended by its own guard.
    ended = {}
    for name, code in (('hung', HANG), ('failed', 'raise SystemExit(1)')):
        log_path = tmp_path / f'{name}.log'
        with open(log_path, 'wb') as log:
            proc = subprocess.Popen([sys.executable, '-c', code], stdout=log,
                                    stderr=subprocess.STDOUT)
        proc.wait(timeout=60)
        assert proc.returncode == 1
        ended[name] = NodeProcess(name, proc, log_path).ended_by_its_shutdown_guard()
    assert ended == {'hung': True, 'failed': False}
    # A log appended to by a later process (a restart, a reused --log-dir): only its own part.
    hung_log = tmp_path / 'hung.log'
    start = hung_log.stat().st_size
    with open(hung_log, 'ab') as log:
        proc = subprocess.Popen([sys.executable, '-c', 'raise SystemExit(1)'], stdout=log,
                                stderr=subprocess.STDOUT)
    proc.wait(timeout=60)
    assert not NodeProcess('hung', proc, hung_log, log_start=start).ended_by_its_shutdown_guard()

