"""Fast DDS segments of killed participants are found (their flock is free) and removed."""
import fcntl
import os
from pathlib import Path
import signal
import subprocess
import sys
import time

from cyclist_state_ros.graph import (SHM_DIR, config_dir, graph_environment,
                                    remove_stale_shared_memory, restart_profile)

PARTICIPANT = ('import rclpy, time\n'
               'from std_msgs.msg import String\n'
               'rclpy.init(); node = rclpy.create_node("shm_probe")\n'
               'node.create_publisher(String, "shm_probe", 10)\n'
               'print("up", flush=True); time.sleep(60)\n')


def _pair(directory: Path, name: str) -> tuple[Path, Path]:
    segment, lock = directory / f'fastrtps_{name}', directory / f'fastrtps_{name}_el'
    segment.write_bytes(b'\0' * 64)
    lock.touch()
    return segment, lock


def test_only_segments_nobody_holds_are_removed(tmp_path):
    live, live_lock = _pair(tmp_path, 'live')
    dead, dead_lock = _pair(tmp_path, 'dead')
    other = tmp_path / 'not_fastdds'
    other.touch()
    fd = os.open(live_lock, os.O_RDWR)
    fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)  # as a running participant does
    try:
        assert remove_stale_shared_memory(tmp_path) == ['fastrtps_dead']
    finally:
        os.close(fd)
    assert live.exists() and live_lock.exists() and other.exists()
    assert not dead.exists() and not dead_lock.exists()


def _held_segments(pid: int) -> set[str]:
    """The segments whose `_el` lock file process pid holds a flock on (/proc/locks): its own,
    whatever else on the machine makes segments meanwhile."""
    held = set()
    for line in Path('/proc/locks').read_text().splitlines():
        fields = line.split()
        if 'FLOCK' in fields and str(pid) in fields:
            held.add(int(fields[fields.index(str(pid)) + 1].rsplit(':', 1)[1]))
    return {p.name[:-len('_el')] for p in SHM_DIR.glob('fastrtps_*_el')
            if p.stat().st_ino in held}


def _start_participant() -> tuple[subprocess.Popen, set[str]]:
    proc = subprocess.Popen([sys.executable, '-c', PARTICIPANT], env=graph_environment(),
                            stdout=subprocess.PIPE, text=True)
    assert proc.stdout.readline().strip() == 'up'
    return proc, {n for n in _held_segments(proc.pid) if not n.startswith('fastrtps_port')}


def test_a_killed_participants_segments_go_a_live_ones_stay():
    killed, own = _start_participant()
    alive, mine = _start_participant()
    try:
        assert own, 'the shared-memory profile gives each participant its own segment'
        killed.send_signal(signal.SIGKILL)
        killed.wait(timeout=10)
        assert all((SHM_DIR / n).exists() for n in own)  # Fast DDS leaves them behind
        removed = set(remove_stale_shared_memory())
        assert own <= removed
        assert not any((SHM_DIR / f).exists() for n in own for f in (n, f'{n}_el'))
        assert mine and all((SHM_DIR / n).exists() for n in mine)
    finally:
        for proc in (killed, alive):
            if proc.poll() is None:
                proc.kill()
            proc.wait(timeout=10)
        time.sleep(0.1)
        remove_stale_shared_memory()


def test_a_restart_profile_pins_a_new_participant_id_and_nothing_else(tmp_path):
    shipped = config_dir() / 'fastdds_shm.xml'
    original = shipped.read_text()
    pinned = restart_profile(shipped, 104, tmp_path)
    assert pinned.parent == tmp_path and shipped.read_text() == original
    text = pinned.read_text()
    assert text.count('<participantID>104</participantID>') == 1
    assert text.replace('\n      <participantID>104</participantID>', '') == original
    # An ID already pinned, or several participants: left to the user's profile.
    assert restart_profile(pinned, 105, tmp_path) is None
    two = tmp_path / 'two.xml'
    two.write_text(original.replace('</profiles>', '<participant profile_name="b"><rtps>'
                                    '</rtps></participant></profiles>'))
    assert restart_profile(two, 105, tmp_path) is None
