"""tdcb2bag on the real TDCB frame and label file: what goes in comes back, errors name files."""
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from cyclist_state_ros.core.camera import camera_to_tdcb_json, tdcb_default_camera
from cyclist_state_ros.data import tdcb
from cyclist_state_ros.data.bag import BagReader
from cyclist_state_ros.data.tdcb_bag import convert_sequence, frame_stamp_ns

CLI = [sys.executable, '-m', 'cyclist_state_ros.cli']
SEQ = '2014-12-04_082614'
REAL_FRAME = 27014


def make_real_root(shared_data: Path, root: Path, n_frames: int = 3) -> list[int]:
    """A TDCB root with the real frame and label file repeated as consecutive frames."""
    src = shared_data / 'tdcb'
    label = json.loads((src / f'tsinghuaDaimlerDataset_{SEQ}_{REAL_FRAME:09d}_labelData.json')
                       .read_text())
    frames = list(range(REAL_FRAME, REAL_FRAME + n_frames))
    for frame in frames:
        image_path = tdcb.tdcb_path(root, 'leftImg8bit', 'test', SEQ, frame)
        image_path.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(src / 'real_frame_leftImg8bit.png', image_path)
        tdcb.write_json_atomic(tdcb.tdcb_path(root, 'labelData', 'test', SEQ, frame),
                               {**label, 'imagename': image_path.name})
        tdcb.write_json_atomic(tdcb.tdcb_path(root, 'camera', 'test', SEQ, frame),
                               camera_to_tdcb_json(tdcb_default_camera()))
    return frames


def test_real_frame_round_trips_through_rosbags_and_mcap(shared_data, tmp_path):
    root = tmp_path / 'tdcb'
    frames = make_real_root(shared_data, root)
    report = convert_sequence(root, 'test', SEQ, tmp_path / 'bag', fps=15.0, scale=0.25)
    assert report.frames == 3 and not report.interrupted
    assert report.messages == {'/camera/image_raw': 3, '/camera/camera_info': 3,
                               '/ground_truth/label_data': 3}
    import cv2
    expected = cv2.resize(tdcb.read_image(shared_data / 'tdcb' / 'real_frame_leftImg8bit.png'),
                          (512, 256), interpolation=cv2.INTER_AREA)
    stamps = [frame_stamp_ns(SEQ, f, 15.0) for f in frames]
    # 2014-12-04 08:26:14 UTC plus frame / fps
    assert stamps[0] == 1417681574_000_000_000 + round(REAL_FRAME * 1e9 / 15.0)

    from rosbags.highlevel import AnyReader
    with AnyReader([tmp_path / 'bag']) as reader:
        images = [(t, reader.deserialize(raw, c.msgtype)) for c, t, raw in reader.messages()
                  if c.topic == '/camera/image_raw']
        labels = [reader.deserialize(raw, c.msgtype) for c, t, raw in reader.messages()
                  if c.topic == '/ground_truth/label_data']
    assert [t for t, _ in images] == stamps
    for t, img in images:
        assert img.encoding == 'bgr8' and (img.width, img.height, img.step) == (512, 256, 1536)
        assert img.header.stamp.sec * 10**9 + img.header.stamp.nanosec == t
        assert np.array_equal(np.asarray(img.data).reshape(256, 512, 3), expected)
    label = json.loads(labels[0].data)
    assert [c['trackid'] for c in label['children']] == [
        'cyclist_400011', 'mopedrider_400007', 'pedestrian_400028', 'cyclist_400012']

    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    with open(next((tmp_path / 'bag').glob('*.mcap')), 'rb') as f:
        decoded = [(ch.topic, m.log_time, d) for _, ch, m, d in make_reader(
            f, decoder_factories=[DecoderFactory()]).iter_decoded_messages()]
    mcap_images = [(t, d) for topic, t, d in decoded if topic == '/camera/image_raw']
    assert [t for t, _ in mcap_images] == stamps
    for _, d in mcap_images:
        assert np.array_equal(np.frombuffer(bytes(d.data), np.uint8).reshape(256, 512, 3), expected)
    infos = [d for topic, _, d in decoded if topic == '/camera/camera_info']
    assert infos[0].k[0] == pytest.approx(2262.52 * 0.25)


def test_missing_and_malformed_files_are_named(shared_data, tmp_path):
    root = tmp_path / 'tdcb'
    frames = make_real_root(shared_data, root, n_frames=2)
    camera = tdcb.tdcb_path(root, 'camera', 'test', SEQ, frames[1])
    camera.unlink()
    res = subprocess.run(CLI + ['tdcb2bag', '--root', str(root), '--split', 'test', '--sequence',
                                SEQ, '--out', str(tmp_path / 'b1'), '--scale', '0.25'],
                         capture_output=True, text=True, timeout=120)
    assert res.returncode == 2 and str(camera) in res.stderr and 'not found' in res.stderr
    camera.write_text('{"intrinsic": {"fx": 1}}')
    res = subprocess.run(CLI + ['tdcb2bag', '--root', str(root), '--split', 'test', '--sequence',
                                SEQ, '--out', str(tmp_path / 'b2'), '--scale', '0.25'],
                         capture_output=True, text=True, timeout=120)
    assert res.returncode == 2 and str(camera) in res.stderr
    label = tdcb.tdcb_path(root, 'labelData', 'test', SEQ, frames[0])
    label.write_text('{"children": [')
    with pytest.raises(ValueError, match=str(label)):
        convert_sequence(root, 'test', SEQ, tmp_path / 'b3', fps=10.0, scale=0.25)
    with pytest.raises(FileNotFoundError, match='no leftImg8bit frames'):
        convert_sequence(root, 'test', 'no-such-seq', tmp_path / 'b4', fps=10.0)
    with pytest.raises(ValueError, match='--fps'):
        convert_sequence(root, 'test', SEQ, tmp_path / 'b5', fps=0.0)


@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGKILL])
def test_interrupted_conversion_leaves_a_readable_bag(shared_data, tmp_path, sig):
    root = tmp_path / 'tdcb'
    n_frames = 80
    make_real_root(shared_data, root, n_frames=n_frames)
    out = tmp_path / 'bag'
    # Ctrl-C's default action in the converter even when this test runs as a background job,
    # whose shell ignores SIGINT for it (inherited: the converter would write every frame).
    proc = subprocess.Popen(CLI + ['tdcb2bag', '--root', str(root), '--split', 'test',
                                   '--sequence', SEQ, '--out', str(out)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and proc.poll() is None:
        files = list(out.glob('*.mcap')) if out.exists() else []
        if files and files[0].stat().st_size > 8_000_000:  # a couple of full frames written
            break
        time.sleep(0.02)
    # Freeze the converter where it is, so the signal lands mid-sequence however fast it runs
    # (it converts tens of frames a second; a poll's delay once let it finish first).
    proc.send_signal(signal.SIGSTOP)
    assert proc.poll() is None, 'conversion finished before it could be interrupted'
    proc.send_signal(sig)
    proc.send_signal(signal.SIGCONT)
    proc.communicate(timeout=60)
    reader = BagReader(out)
    counts = reader.count()
    assert 1 <= counts['/camera/image_raw'] < n_frames
    if sig == signal.SIGINT:
        assert proc.returncode == 130 and not reader.truncated
        assert (out / 'metadata.yaml').is_file()
    else:
        assert reader.truncated
    last = [m for m in reader.messages(['/camera/image_raw'])][-1].decode()
    assert (last.width, last.height, len(last.data)) == (2048, 1024, 2048 * 1024 * 3)
