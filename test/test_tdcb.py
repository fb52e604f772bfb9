"""TDCB layout: names, listing, labelData and camera JSON round trips, the real label file."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from cyclist_state_ros.core.camera import tdcb_default_camera
from cyclist_state_ros.data.tdcb import (LabelBox, LabelFile, list_frames, list_sequences,
                                         parse_tdcb_name, read_camera, read_image,
                                         read_label_file, tdcb_path, write_camera, write_image,
                                         write_label_file)

REAL = 'tdcb/tsinghuaDaimlerDataset_2014-12-04_082614_000027014_labelData.json'


def test_real_label_file_parses_exactly_and_round_trips(shared_data: Path, tmp_path: Path) -> None:
    path = shared_data / REAL
    raw = json.loads(path.read_text())
    label = read_label_file(path)
    assert label.imagename == 'tsinghuaDaimlerDataset_2014-12-04_082614_000027014_leftImg8bit.png'
    assert [b.identity for b in label.children] == ['cyclist', 'mopedrider', 'pedestrian',
                                                     'cyclist']
    first = label.children[0]
    assert (first.mincol, first.minrow, first.maxcol, first.maxrow) == (154, 439, 245, 632)
    assert first.trackid == 'cyclist_400011' and first.uniqueid == 402750
    assert label.children[1].tags == ['occluded>40']
    assert label.extra == {'@converter': 'LabelTool', '@source': '',
                           '@date': 'Mon Aug 01 11:01:24 2016', '@version': 3}
    assert label.to_dict() == raw
    out = tmp_path / path.name
    write_label_file(out, label)
    assert json.loads(out.read_text()) == raw
    name = parse_tdcb_name(path)
    assert (name.sequence, name.frame, name.type, name.ext) == ('2014-12-04_082614', 27014,
                                                                'labelData', '.json')


def test_paths_round_trip_through_the_parser(tmp_path: Path) -> None:
    for seq in ('2014-12-04_082614', 'synth-crossing_collision-s12', 'a_b_c'):
        p = tdcb_path(tmp_path, 'leftImg8bit', 'train', seq, 42)
        assert p == (tmp_path / 'leftImg8bit' / 'train' / 'tsinghuaDaimlerDataset'
                     / f'tsinghuaDaimlerDataset_{seq}_000000042_leftImg8bit.png')
        parsed = parse_tdcb_name(p.name)
        assert (parsed.sequence, parsed.frame, parsed.type, parsed.ext) == (seq, 42,
                                                                            'leftImg8bit', '.png')
    with pytest.raises(ValueError, match='not a TDCB file name'):
        parse_tdcb_name('image_0001.png')
    with pytest.raises(ValueError, match='9 digits'):
        tdcb_path(tmp_path, 'labelData', 'train', 'x', 10 ** 9)


def test_listing_sequences_and_frames_sorted_by_counter(tmp_path: Path) -> None:
    image = np.full((8, 16, 3), 100, np.uint8)
    for seq, frames in (('s_b', [10, 9, 100]), ('s_a', [3])):
        for f in frames:
            write_image(tdcb_path(tmp_path, 'leftImg8bit', 'valid', seq, f), image)
    (tmp_path / 'leftImg8bit' / 'valid' / 'tsinghuaDaimlerDataset' / 'notes.txt').write_text('x')
    assert list_sequences(tmp_path, 'valid') == ['s_a', 's_b']
    assert list_frames(tmp_path, 'valid', 's_b') == [9, 10, 100]
    assert read_image(tdcb_path(tmp_path, 'leftImg8bit', 'valid', 's_a', 3)).shape == (8, 16, 3)
    with pytest.raises(FileNotFoundError, match="no leftImg8bit frames of sequence 'zz'"):
        list_frames(tmp_path, 'valid', 'zz')
    with pytest.raises(FileNotFoundError, match='train'):
        list_sequences(tmp_path, 'train')


def test_label_and_camera_write_read(tmp_path: Path) -> None:
    label = LabelFile(imagename='img.png', children=[
        LabelBox(mincol=1, minrow=2, maxcol=30, maxrow=60, identity='cyclist',
                 trackid='cyclist_000001', uniqueid=7, tags=['occluded>10'], score=0.5)])
    path = tmp_path / 'l.json'
    write_label_file(path, label)
    back = read_label_file(path)
    assert back == label and back.children[0].height == 58
    cam = tdcb_default_camera(1024, 512)
    write_camera(tmp_path / 'c.json', cam)
    assert read_camera(tmp_path / 'c.json', 1024, 512) == cam


@pytest.mark.parametrize('mutate, match', [
    (lambda d: d['children'][0].pop('mincol'), "children\\[0\\]: missing field 'mincol'"),
    (lambda d: d['children'][0].update(identity='car'), "field 'identity' must be one of"),
    (lambda d: d['children'][0].update(maxrow=1.5), "'maxrow' must be an integer"),
    (lambda d: d['children'][0].update(tags='occluded>10'), "'tags' must be a list"),
    (lambda d: d.pop('imagename'), "'imagename'"),
])
def test_bad_label_files_name_file_and_field(tmp_path: Path, mutate, match) -> None:
    data = {'imagename': 'a.png', 'identity': 'entitylist', 'tags': [], 'children': [
        {'mincol': 1, 'minrow': 1, 'maxcol': 5, 'maxrow': 9, 'identity': 'cyclist', 'tags': [],
         'uniqueid': 1, 'trackid': 'cyclist_000001', 'type': 'rect', 'children': []}]}
    mutate(data)
    path = tmp_path / 'bad_labelData.json'
    path.write_text(json.dumps(data))
    with pytest.raises(ValueError, match=match) as info:
        read_label_file(path)
    assert str(path) in str(info.value)


def test_missing_and_broken_files_are_named(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError, match='nope.json'):
        read_label_file(tmp_path / 'nope.json')
    broken = tmp_path / 'broken.json'
    broken.write_text('{"intrinsic": ')
    with pytest.raises(ValueError, match='broken.json: not valid JSON'):
        read_camera(broken)
    broken.write_text('{"intrinsic": {"fx": 1}}')
    with pytest.raises(ValueError, match='broken.json'):
        read_camera(broken)
    with pytest.raises(FileNotFoundError, match='x.png'):
        read_image(tmp_path / 'x.png')
