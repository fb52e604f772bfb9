"""`cyclist-state synth` output: TDCB files read back, ground truth agrees, VIA merges, Ctrl-C."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from cyclist_state_ros.cli import main
from cyclist_state_ros.core.camera import tdcb_default_camera
from cyclist_state_ros.core.ellipse import ellipse_bounding_box
from cyclist_state_ros.data.groundtruth import ground_truth_path, read_ground_truth
from cyclist_state_ros.data.synth import render as render_module
from cyclist_state_ros.data.tdcb import (list_frames, list_sequences, parse_tdcb_name,
                                         read_camera, read_image, read_label_file, tdcb_path)
from cyclist_state_ros.data.via import read_via

ARGS = ['--frames', '12', '--fps', '10', '--width', '512', '--height', '256', '--split', 'valid']


def _synth(root: Path, *extra: str) -> int:
    return main(['synth', '--out', str(root), *ARGS, *extra])


def test_sequence_reads_back_through_the_tdcb_reader(tmp_path: Path) -> None:
    assert _synth(tmp_path, '--scenario', 'multi', '--seed', '5') == 0
    (seq,) = list_sequences(tmp_path, 'valid')
    assert seq == 'synth-multi-s5'
    frames = list_frames(tmp_path, 'valid', seq)
    assert frames == list(range(12))
    truth = read_ground_truth(ground_truth_path(tmp_path, 'valid', seq))
    assert truth.sequence == seq and truth.scenario == 'multi' and len(truth.frames) == 12
    assert truth.fps == 10.0 and (truth.image_width, truth.image_height) == (512, 256)
    cam = tdcb_default_camera(512, 256)
    trackids = {c.trackid for c in truth.collisions}
    assert len(trackids) >= 2
    labelled = 0
    for f, ft in zip(frames, truth.frames):
        image = read_image(tdcb_path(tmp_path, 'leftImg8bit', 'valid', seq, f))
        assert image.shape == (256, 512, 3)
        assert read_camera(tdcb_path(tmp_path, 'camera', 'valid', seq, f), 512, 256) == cam
        label = read_label_file(tdcb_path(tmp_path, 'labelData', 'valid', seq, f))
        assert parse_tdcb_name(label.imagename).type == 'leftImg8bit'
        assert ft.frame == f and ft.time == pytest.approx(f / 10.0)
        assert {c.trackid for c in ft.cyclists} == trackids
        for box in label.children:
            labelled += 1
            assert box.identity == 'cyclist' and box.trackid in trackids
            assert box.trackid.startswith('cyclist_') and len(box.trackid) == len('cyclist_') + 6
            assert set(box.tags) <= {'out_of_image', 'occluded>10', 'occluded>40', 'occluded>80'}
            assert 0 <= box.mincol < box.maxcol < 512 and 0 <= box.minrow < box.maxrow < 256
            # Each fully visible wheel of this cyclist lies inside its box.
            for wt in ft.wheels:
                if wt.trackid == box.trackid and wt.visible_fraction == 1.0:
                    x0, y0, x1, y1 = ellipse_bounding_box(wt.ellipse)
                    assert box.mincol - 1 <= x0 and x1 <= box.maxcol + 1
                    assert box.minrow - 1 <= y0 and y1 <= box.maxrow + 1
        uniques = [b.uniqueid for b in label.children]
        assert len(set(uniques)) == len(uniques)
    assert labelled > 0
    via = read_via(tmp_path / 'via' / 'valid' / 'via_region_data.json')
    assert len(via) == 12
    for f, ft in zip(frames, truth.frames):
        name = tdcb_path(tmp_path, 'leftImg8bit', 'valid', seq, f).name
        expected = [wt for wt in ft.wheels if wt.visible_fraction >= 0.25]
        regions = via[name]
        assert len(regions) == len(expected)
        for region, wt in zip(regions, expected):
            assert region.shape == 'ellipse' and region.wheel == wt.wheel
            assert region.ellipse.center_x == pytest.approx(wt.ellipse.center_x)
            assert region.ellipse.semi_major == pytest.approx(wt.ellipse.semi_major)


def test_collision_truth_is_recorded_with_frame_and_time(tmp_path: Path) -> None:
    assert _synth(tmp_path, '--scenario', 'crossing_collision', '--seed', '2') == 0
    seq = 'synth-crossing_collision-s2'
    truth = read_ground_truth(ground_truth_path(tmp_path, 'valid', seq))
    (col,) = truth.collisions
    assert col.collides and 0.7 * 1.1 <= col.time <= 0.85 * 1.1
    assert truth.frames[col.frame].time >= col.time > truth.frames[col.frame - 1].time
    # The recorded state at the collision frame puts the cyclist's segment in the footprint
    # or within the distance it travels in one frame.
    state = next(c for c in truth.frames[col.frame].cyclists if c.trackid == col.trackid)
    half = state.wheelbase / 2
    pts = np.array([[state.x + s * half * np.cos(state.heading),
                     state.y + s * half * np.sin(state.heading)] for s in np.linspace(-1, 1, 21)])
    from cyclist_state_ros.core.ego import EgoVehicle
    ego = EgoVehicle(**truth.ego_vehicle)
    assert ego.distance(pts).min() < 0.1 * (state.speed + truth.frames[0].ego.speed)
    # Before the contact every recorded frame keeps the cyclist out of the footprint.
    for ft in truth.frames[:col.frame]:
        st = next(c for c in ft.cyclists if c.trackid == col.trackid)
        seg = np.array([[st.x + s * half * np.cos(st.heading),
                         st.y + s * half * np.sin(st.heading)] for s in np.linspace(-1, 1, 21)])
        assert not ego.contains(seg).any()


def test_output_is_deterministic_per_seed(tmp_path: Path) -> None:
    a, b = tmp_path / 'a', tmp_path / 'b'
    for root in (a, b):
        assert main(['synth', '--out', str(root), '--scenario', 'oncoming', '--seed', '3',
                     '--frames', '3', '--width', '256', '--height', '128']) == 0
    files_a = sorted(p.relative_to(a) for p in a.rglob('*') if p.is_file())
    files_b = sorted(p.relative_to(b) for p in b.rglob('*') if p.is_file())
    assert files_a == files_b and len(files_a) >= 3 * 3 + 2
    for rel in files_a:
        if rel.suffix in ('.png', '.json'):
            assert (a / rel).read_bytes() == (b / rel).read_bytes(), rel


def test_adding_sequences_merges_the_via_file(tmp_path: Path) -> None:
    assert main(['synth', '--out', str(tmp_path), '--scenario', 'random', '--seed', '1',
                 '--sequences', '2', '--frames', '2', '--width', '256', '--height', '128']) == 0
    assert main(['synth', '--out', str(tmp_path), '--scenario', 'kerb_stop', '--seed', '9',
                 '--frames', '2', '--width', '256', '--height', '128']) == 0
    seqs = list_sequences(tmp_path, 'train')
    assert len(seqs) == 3
    via = json.loads((tmp_path / 'via' / 'train' / 'via_region_data.json').read_text())
    assert len(via) == 6


def test_ctrl_c_leaves_only_complete_files(tmp_path: Path, monkeypatch) -> None:
    original = render_module.SequenceRenderer.render

    def interrupted(self, index: int):
        if index == 3:
            raise KeyboardInterrupt
        return original(self, index)

    monkeypatch.setattr(render_module.SequenceRenderer, 'render', interrupted)
    assert _synth(tmp_path, '--scenario', 'oncoming') == 130
    files = [p for p in tmp_path.rglob('*') if p.is_file()]
    assert not [p for p in files if '.tmp' in p.name]
    assert len(list((tmp_path / 'leftImg8bit').rglob('*.png'))) == 3
    for p in (tmp_path / 'labelData').rglob('*.json'):
        read_label_file(p)
    # No ground truth for the unfinished sequence.
    assert not (tmp_path / 'groundtruth').exists()


@pytest.mark.parametrize('extra, message', [
    (['--scenario', 'nope'], "unknown scenario 'nope'"),
    (['--frames', '0'], '--frames must be >= 1'),
    (['--fps', '0'], '--fps must be > 0'),
    (['--fps', '-2'], '--fps must be > 0'),
    (['--backgrounds', '/nonexistent/bg'], 'backgrounds folder not found'),
])
def test_bad_arguments_give_clear_errors(tmp_path: Path, capsys, extra, message) -> None:
    assert main(['synth', '--out', str(tmp_path), *extra]) == 2
    assert message in capsys.readouterr().err


def test_real_photo_backgrounds_are_used_not_copied(tmp_path: Path, shared_data: Path) -> None:
    out = tmp_path / 'out'
    assert main(['synth', '--out', str(out), '--scenario', 'same_direction', '--seed', '4',
                 '--frames', '2', '--width', '256', '--height', '128', '--backgrounds',
                 str(shared_data / 'backgrounds')]) == 0
    written = sorted(p.name for p in out.rglob('*') if p.is_file())
    assert not [n for n in written if n.endswith('.jpg')]
    truth = read_ground_truth(ground_truth_path(out, 'train', 'synth-same_direction-s4'))
    assert len(truth.frames) == 2
    # The backdrop is the photo: its sky rows carry the photo's texture, not the procedural sky.
    from cyclist_state_ros.data.synth.render import SequenceRenderer, load_backgrounds
    from cyclist_state_ros.data.synth.scenarios import sample_scene
    cam = tdcb_default_camera(256, 128)
    scene = sample_scene('same_direction', 4, 2, 10.0, cam)
    photos = load_backgrounds(shared_data / 'backgrounds')
    with_photo = SequenceRenderer(scene, cam, 4, photos)
    assert with_photo.photo is not None and with_photo.photo.shape == (128, 256, 3)
    background = with_photo._background(0.0, 0.0, 0.0, 0.0)
    assert np.array_equal(background, with_photo.photo)
