"""Start the three nodes as separate processes, watch them, stop them cleanly.

Used by `cyclist-state run` and `cyclist-state bench`. Each node gets its config/<node>.param.yaml,
the user's extra parameter file, and the Fast DDS shared-memory profile for large images.
"""
from __future__ import annotations

from dataclasses import dataclass, field
import fcntl
import os
from pathlib import Path
import re
import signal
import subprocess
import sys
import threading
import time
from typing import Callable

NODE_NAMES = ('wheel_detector', 'ellipse_fitter', 'collision_predictor')
# Started only when asked for (`cyclist-state run --debug-image`).
OPTIONAL_NODE_NAMES = ('debug_overlay',)
# Parameter files a node loads before its own: the overlay draws with the predictor's mounting.
SHARED_PARAM_FILES = {'debug_overlay': ('collision_predictor',)}


def config_dir() -> Path:
    """config/ of the source tree, or share/cyclist_state_ros/config of an install."""
    here = Path(__file__).resolve().parents[1] / 'config'
    if here.is_dir():
        return here
    return Path(sys.prefix) / 'share' / 'cyclist_state_ros' / 'config'


def graph_environment(shared_memory: bool = True) -> dict[str, str]:
    env = os.environ.copy()
    env.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    if shared_memory:
        env['FASTRTPS_DEFAULT_PROFILES_FILE'] = str(config_dir() / 'fastdds_shm.xml')
    env['PYTHONUNBUFFERED'] = '1'
    return env


# What NodeGraph.stop sends a node still up after its timeout before it kills it: the node
# writes every thread's stack to its log (nodes/common.py run_node), so a hang says where.
STACK_DUMP_SIGNAL = signal.SIGUSR1
STACK_DUMP_WAIT_S = 1.0

# Participant IDs for restarted nodes, above the ones Fast DDS hands out to the first comers.
RESTART_PARTICIPANT_ID_BASE = 100


def restart_profile(profile: Path, participant_id: int, out_dir: Path) -> Path | None:
    """A copy of a Fast DDS profile file that pins the participant ID; its path.

    A participant's shared-memory ports are named after its ID, and a restarted process would
    get the dead one's ID back (the lowest free). Its peers still hold the dead process's port
    mapped and keep writing into that stale segment, so the restarted node is matched but never
    receives (Fast DDS 2.14, eProsima/Fast-DDS#5053, #5469). A new ID means new ports.
    None for a profile this cannot edit safely (several participants, or an ID already set)."""
    text = profile.read_text()
    if '<participantID>' in text or text.count('<rtps>') != 1:
        return None
    out_dir.mkdir(parents=True, exist_ok=True)
    path = out_dir / f'{profile.stem}.participant{participant_id}.xml'
    path.write_text(text.replace(
        '<rtps>', f'<rtps>\n      <participantID>{participant_id}</participantID>', 1))
    return path


def wait_for_graph(checks: list[tuple[str, Callable[[], bool]]], graph: 'NodeGraph',
                   timeout_s: float) -> list[str]:
    """Poll (description, is_ready) checks until all pass; returns what is still pending.

    Stops early when a node process dies (its name then leads the pending list).
    """
    deadline = time.monotonic() + timeout_s
    pending = [d for d, _ in checks]
    while time.monotonic() < deadline:
        dead = [n.name for n in graph.nodes.values() if not n.alive]
        if dead:
            return [f'node {name} died' for name in dead] + pending
        pending = [d for d, ready in checks if not ready()]
        if not pending:
            return []
        time.sleep(0.1)
    return pending


SHM_DIR = Path('/dev/shm')


def remove_stale_shared_memory(directory: Path = SHM_DIR) -> list[str]:
    """Delete Fast DDS shared-memory segments that no live process holds; their names.

    A participant holds an exclusive flock on each segment's `<name>_el` file while it lives.
    One that dies without shutting down (SIGKILL, OOM) leaves both files behind, and with the
    large-image profile each segment is 268 MB of RAM until the files are removed."""
    removed = []
    for lock_path in sorted(directory.glob('fastrtps_*_el')):
        try:
            fd = os.open(lock_path, os.O_RDWR)
        except OSError:
            continue  # gone meanwhile, or another user's
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            os.close(fd)
            continue  # held: its participant is alive
        try:
            segment = lock_path.with_name(lock_path.name[:-len('_el')])
            for path in (segment, lock_path):
                try:
                    path.unlink()
                except FileNotFoundError:
                    pass
            removed.append(segment.name)
        finally:
            os.close(fd)
    return removed


def _die_with_parent() -> None:
    """In the child before exec: get SIGTERM when the launching process dies, even by SIGKILL."""
    import ctypes
    pr_set_pdeathsig = 1
    ctypes.CDLL('libc.so.6', use_errno=True).prctl(pr_set_pdeathsig, signal.SIGTERM)


def spin_in_background(executor, stop: threading.Event) -> threading.Thread:
    """Spin an executor on a daemon thread until stop is set."""
    from rclpy.executors import ExternalShutdownException

    def spin() -> None:
        while not stop.is_set():
            try:
                executor.spin_once(timeout_sec=0.05)
            except ExternalShutdownException:
                return  # Ctrl-C shut rclpy down: the main thread sees it and reports it
            except Exception:  # noqa: BLE001  shutdown races end the loop
                if stop.is_set():
                    return
                raise
    thread = threading.Thread(target=spin, daemon=True)
    thread.start()
    return thread


@dataclass
class NodeProcess:
    name: str
    process: subprocess.Popen
    log_path: Path
    reported_dead: bool = False
    log_start: int = 0  # where this process's part of the log begins (logs are appended to)

    @property
    def alive(self) -> bool:
        return self.process.poll() is None

    def ended_by_its_shutdown_guard(self) -> bool:
        """Whether the node exited 1 because its teardown hung (nodes/common.py
        _exit_if_shutdown_hangs: faulthandler's 'Timeout (H:MM:SS)!' and the stacks in its log):
        its work was done, DDS did not let it go."""
        if self.process.returncode != 1:
            return False
        try:
            with open(self.log_path, 'rb') as f:
                f.seek(self.log_start)
                log = f.read().decode(errors='replace')
        except OSError:
            return False
        return re.search(r'^Timeout \(\d+:\d\d:\d\d(\.\d+)?\)!$', log, re.MULTILINE) is not None

    def log_tail(self, lines: int = 15) -> str:
        try:
            return '\n'.join(self.log_path.read_text(errors='replace').splitlines()[-lines:])
        except OSError:
            return ''


@dataclass
class NodeGraph:
    """The running node processes. Use as a context manager: exit stops them all."""

    log_dir: Path
    params_file: Path | None = None
    node_args: dict[str, list[str]] = field(default_factory=dict)
    nodes: dict[str, NodeProcess] = field(default_factory=dict)
    restarts: int = 0

    def start(self, names: tuple[str, ...] = NODE_NAMES) -> None:
        self.log_dir.mkdir(parents=True, exist_ok=True)
        env = graph_environment()
        for name in names:
            self.start_node(name, env)

    def start_node(self, name: str, env: dict[str, str] | None = None) -> NodeProcess:
        if name not in NODE_NAMES + OPTIONAL_NODE_NAMES:
            raise ValueError(f'unknown node {name!r}; nodes are '
                             f'{", ".join(NODE_NAMES + OPTIONAL_NODE_NAMES)}')
        cmd = [sys.executable, '-m', f'cyclist_state_ros.nodes.{name}', '--ros-args']
        for config in (*SHARED_PARAM_FILES.get(name, ()), name):
            default_params = config_dir() / f'{config}.param.yaml'
            if default_params.is_file():
                cmd += ['--params-file', str(default_params)]
        if self.params_file is not None:
            if not Path(self.params_file).is_file():
                raise FileNotFoundError(f'{self.params_file}: parameter file not found')
            cmd += ['--params-file', str(self.params_file)]
        cmd += self.node_args.get(name, [])
        env = dict(env or graph_environment())
        profile = env.get('FASTRTPS_DEFAULT_PROFILES_FILE')
        if name in self.nodes and profile:
            # A restart: new shared-memory ports, not the dead process's (see restart_profile).
            pinned = restart_profile(Path(profile), RESTART_PARTICIPANT_ID_BASE + self.restarts,
                                     self.log_dir)
            if pinned is not None:
                env['FASTRTPS_DEFAULT_PROFILES_FILE'] = str(pinned)
                self.restarts += 1
        log_path = self.log_dir / f'{name}.log'
        log = open(log_path, 'ab')
        log_start = log.tell()
        # Own session: a terminal's Ctrl-C reaches only the launcher, which stops the nodes in
        # order; and no orphans if the launcher is killed.
        proc = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT,
                                env=env, start_new_session=True,
                                preexec_fn=_die_with_parent)
        log.close()
        self.nodes[name] = NodeProcess(name, proc, log_path, log_start=log_start)
        return self.nodes[name]

    def dead_nodes(self) -> list[NodeProcess]:
        """Nodes that exited since start (each reported once)."""
        dead = []
        for node in self.nodes.values():
            if not node.alive and not node.reported_dead:
                node.reported_dead = True
                dead.append(node)
        return dead

    def kill_node(self, name: str) -> None:
        """Hard-kill one node (fault injection for tests)."""
        node = self.nodes[name]
        node.process.kill()
        node.process.wait(timeout=10)
        node.reported_dead = True

    def stop(self, timeout: float = 10.0) -> dict[str, int]:
        """SIGINT every node, then SIGKILL (after asking for its stacks) what is still up after
        timeout; exit codes by name.

        Together, not one at a time: a node stopped while its peers' goodbyes are still being
        handled hung in Fast DDS far more often (README, Nodes).
        """
        for node in self.nodes.values():
            if node.alive:
                node.process.send_signal(signal.SIGINT)
        deadline = time.monotonic() + timeout
        codes = {}
        for name, node in self.nodes.items():
            try:
                codes[name] = node.process.wait(timeout=max(0.1, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                codes[name] = self._kill_with_stacks(node)
        if any(code != 0 for code in codes.values()):
            remove_stale_shared_memory()  # a node that was killed left its segments behind
        return codes

    def _kill_with_stacks(self, node: NodeProcess) -> int:
        """SIGKILL a node that ignored SIGINT, after asking it for every thread's stack.

        The node's C-level handler (nodes/common.py run_node) writes them to its log however its
        main thread is stuck. A node that no longer has that handler (past interpreter shutdown)
        dies of the signal itself: exit code -SIGUSR1 says so.
        """
        node.process.send_signal(STACK_DUMP_SIGNAL)
        try:
            return node.process.wait(timeout=STACK_DUMP_WAIT_S)
        except subprocess.TimeoutExpired:
            node.process.kill()
            return node.process.wait()

    def __enter__(self) -> 'NodeGraph':
        return self

    def __exit__(self, *exc) -> None:
        self.stop()
