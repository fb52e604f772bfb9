"""The whole graph, separate processes over real DDS, replaying each sample bag in bags/.

Collision bags must reach WARNING or above before the ground-truth contact; clear bags must never
go above CAUTION. Bags play at quarter speed so two loaded cores keep up deterministically.
"""
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from cyclist_state_ros import conversions
from cyclist_state_ros.core.types import LEVEL_CAUTION, LEVEL_CRITICAL, LEVEL_WARNING
from cyclist_state_ros.data.bag import BagReader

ROOT = Path(__file__).resolve().parents[1]
CLI = [sys.executable, '-m', 'cyclist_state_ros.cli']
BAGS = sorted(p for p in (ROOT / 'bags').glob('*') if (p / 'metadata.yaml').is_file())


def ground_truth_contact_ns(bag: Path) -> int | None:
    """Stamp of the first true contact, from /ground_truth/collisions (stamp + true TTC)."""
    contacts = []
    for m in BagReader(bag).messages(['/ground_truth/collisions']):
        msg = m.decode()
        stamp = conversions.stamp_to_ns(msg.header.stamp)
        contacts += [stamp + round(w.time_to_collision * 1e9) for w in msg.warnings
                     if w.level == LEVEL_CRITICAL and math.isfinite(w.time_to_collision)]
    return min(contacts) if contacts else None


def recorded_levels(recording: Path) -> list[tuple[int, int]]:
    out = []
    for m in BagReader(recording).messages(['/cyclist/collision_warnings']):
        msg = m.decode()
        out.append((conversions.stamp_to_ns(msg.header.stamp), msg.max_level))
    return sorted(out)


def process_alive(pid: int) -> bool:
    try:
        state = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()[0]
    except (FileNotFoundError, ProcessLookupError):
        return False
    return state not in ('Z', 'X')


def test_sample_bags_exist():
    names = {b.name for b in BAGS}
    assert {'crossing_collision', 'crossing_clear', 'same_direction'} <= names, \
        'no sample bags in bags/: `make test` renders them (scripts/make_sample_bags.sh)'
    assert any(ground_truth_contact_ns(b) is not None for b in BAGS)


@pytest.mark.parametrize('bag', BAGS, ids=[b.name for b in BAGS])
def test_bag_replayed_through_the_graph(bag, tmp_path):
    recording = tmp_path / 'recording'
    res = subprocess.run(CLI + ['run', '--bag', str(bag), '--rate', '0.25', '--record',
                                str(recording), '--log-dir', str(tmp_path / 'logs')],
                         capture_output=True, text=True, timeout=600)
    assert res.returncode == 0, res.stdout + res.stderr
    assert 'bag done' in res.stdout
    levels = recorded_levels(recording)
    n_images = BagReader(bag).count()['/camera/image_raw']
    assert len(levels) >= 0.9 * n_images, f'{len(levels)} warning arrays for {n_images} frames'
    contact = ground_truth_contact_ns(bag)
    if contact is not None:
        warned = [stamp for stamp, level in levels if level >= LEVEL_WARNING]
        assert warned, f'no WARNING in a collision bag:\n{res.stdout}'
        lead_s = (contact - warned[0]) / 1e9
        print(f'{bag.name}: first WARNING {lead_s:.2f} s before contact')
        assert lead_s > 0
        assert 'WARNING' in res.stdout or 'CRITICAL' in res.stdout  # echoed as on the display
    else:
        assert max(level for _, level in levels) <= LEVEL_CAUTION, res.stdout


def test_recording_of_a_killed_run_is_readable(tmp_path):
    bag = ROOT / 'bags' / 'crossing_collision'
    recording = tmp_path / 'recording'
    proc = subprocess.Popen(CLI + ['run', '--bag', str(bag), '--rate', '0.25', '--record',
                                   str(recording), '--log-dir', str(tmp_path / 'logs')],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        deadline = time.monotonic() + 300
        while time.monotonic() < deadline and proc.poll() is None:
            files = list(recording.glob('*.mcap')) if recording.exists() else []
            if files and files[0].stat().st_size > 3_000_000:
                break
            time.sleep(0.1)
        assert proc.poll() is None, proc.stdout.read()
        children = [int(p) for p in subprocess.run(['pgrep', '-P', str(proc.pid)],
                                                    capture_output=True, text=True).stdout.split()]
        assert len(children) == 3
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    reader = BagReader(recording)
    assert reader.truncated
    counts = reader.count()
    assert counts['/camera/image_raw'] >= 3
    last = list(reader.messages(['/camera/image_raw']))[-1].decode()
    assert len(last.data) == last.height * last.step
    # The nodes die with their launcher: no orphans left on the graph.
    deadline = time.monotonic() + 20
    while time.monotonic() < deadline and any(map(process_alive, children)):
        time.sleep(0.1)
    assert not [c for c in children if process_alive(c)]


def start_run(tmp_path: Path, rate: float) -> subprocess.Popen:
    return subprocess.Popen(CLI + ['run', '--bag', str(ROOT / 'bags' / 'crossing_collision'),
                                   '--rate', str(rate), '--log-dir', str(tmp_path / 'logs')],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def wait_for_line(proc: subprocess.Popen, text: str, timeout: float) -> list[str]:
    lines = []
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        line = proc.stdout.readline()
        if not line:
            break
        lines.append(line)
        if text in line:
            return lines
    raise AssertionError(f'{text!r} not printed; got {lines}')


def test_ctrl_c_stops_every_process_cleanly(tmp_path):
    proc = start_run(tmp_path, rate=0.1)
    try:
        wait_for_line(proc, 'graph ready', 300)
        children = [int(p) for p in subprocess.run(['pgrep', '-P', str(proc.pid)],
                                                    capture_output=True, text=True).stdout.split()]
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130, err
    assert 'interrupted: stopping every node' in out
    assert len(children) == 3 and not [c for c in children if process_alive(c)]


def test_a_node_that_dies_fails_the_run_loudly(tmp_path):
    proc = start_run(tmp_path, rate=0.1)
    try:
        wait_for_line(proc, 'graph ready', 300)
        fitter = subprocess.run(['pgrep', '-P', str(proc.pid), '-f', 'nodes.ellipse_fitter'],
                                capture_output=True, text=True).stdout.split()
        assert len(fitter) == 1
        os.kill(int(fitter[0]), signal.SIGKILL)
        out, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 1
    assert 'error: node ellipse_fitter died (exit code -9)' in err


def test_debug_overlay_is_published_recorded_and_written_as_video(tmp_path):
    import cv2
    import numpy as np
    bag = ROOT / 'bags' / 'crossing_collision'
    recording, video = tmp_path / 'recording', tmp_path / 'overlay.mp4'
    # A fifth of real time: on a slow day this 2-core machine runs the graph and the overlay at
    # ~3 frames/s, and frames it cannot keep up with are dropped (a count, not a benchmark).
    res = subprocess.run(CLI + ['run', '--bag', str(bag), '--rate', '0.2', '--record',
                                str(recording), '--video', str(video), '--log-dir',
                                str(tmp_path / 'logs')],
                         capture_output=True, text=True, timeout=600)
    assert res.returncode == 0, res.stdout + res.stderr
    assert 'debug_overlay' in res.stdout.splitlines()[0]
    images = {m.log_time_ns: m for m in BagReader(bag).messages(['/camera/image_raw'])}
    overlays = [m.decode() for m in BagReader(recording).messages(['/cyclist/debug_image'])]
    assert len(overlays) >= 0.9 * len(images), f'{len(overlays)} overlays for {len(images)}'
    image_stamps = {conversions.stamp_to_ns(m.decode().header.stamp) for m in images.values()}
    assert {conversions.stamp_to_ns(o.header.stamp) for o in overlays} <= image_stamps
    assert (overlays[0].width, overlays[0].height, overlays[0].encoding) == (512, 256, 'bgr8')
    capture = cv2.VideoCapture(str(video))
    # Skipped frames are filled, so the video spans the bag at its own 10 Hz.
    assert capture.get(cv2.CAP_PROP_FPS) == 10.0
    assert 0.9 * len(images) <= capture.get(cv2.CAP_PROP_FRAME_COUNT) <= len(images)
    frames = []
    while (frame := capture.read())[0]:
        frames.append(frame[1])
    # The collision is CRITICAL before contact: those frames have the red border.
    red = [bool((np.abs(f[2:-2, 1].astype(int) - (0, 0, 255)).sum(axis=1) < 90).mean() > 0.8)
           for f in frames]
    assert any(red[len(red) // 2:]) and not red[0], red
