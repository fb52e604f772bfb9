"""VIA wheel labels: every shape to a box, ellipses for ellipse and circle, merge on write."""
from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from cyclist_state_ros.core.types import Ellipse, WHEEL_FRONT, WHEEL_REAR, WHEEL_UNKNOWN
from cyclist_state_ros.data.via import ViaImage, ViaRegion, read_via, write_via


def _region(shape: dict, wheel: str | None = 'front') -> dict:
    return {'shape_attributes': shape,
            'region_attributes': {} if wheel is None else {'wheel': wheel}}


def test_every_shape_gives_a_box(tmp_path: Path) -> None:
    data = {'a.png123': {'filename': 'a.png', 'size': 123, 'file_attributes': {}, 'regions': [
        _region({'name': 'polygon', 'all_points_x': [10, 30, 20], 'all_points_y': [5, 8, 40]}),
        _region({'name': 'rect', 'x': 1, 'y': 2, 'width': 10, 'height': 20}, 'rear'),
        _region({'name': 'circle', 'cx': 50, 'cy': 60, 'r': 5}, 'Rear'),
        _region({'name': 'ellipse', 'cx': 100, 'cy': 50, 'rx': 20, 'ry': 10,
                 'theta': math.pi / 2}, None)]}}
    path = tmp_path / 'via_region_data.json'
    path.write_text(json.dumps(data))
    regions = read_via(path)['a.png']
    assert [r.shape for r in regions] == ['polygon', 'rect', 'circle', 'ellipse']
    assert [r.wheel for r in regions] == [WHEEL_FRONT, WHEEL_REAR, WHEEL_REAR, WHEEL_UNKNOWN]
    assert regions[0].box == (10, 5, 30, 40) and regions[0].ellipse is None
    assert regions[1].box == (1, 2, 11, 22)
    assert regions[2].box == pytest.approx((45, 55, 55, 65))
    assert regions[2].ellipse == Ellipse(50, 60, 5, 5, 0)
    # theta = 90 deg: the 20 px axis is vertical.
    assert regions[3].box == pytest.approx((90, 30, 110, 70))
    assert regions[3].ellipse.semi_major == 20 and regions[3].ellipse.angle == pytest.approx(
        math.pi / 2)


def test_via1_regions_dict_and_project_file(tmp_path: Path) -> None:
    entry = {'filename': 'b.png', 'size': 1, 'regions': {
        '1': _region({'name': 'rect', 'x': 0, 'y': 0, 'width': 2, 'height': 2}, 'rear'),
        '0': _region({'name': 'rect', 'x': 5, 'y': 5, 'width': 2, 'height': 2})}}
    path = tmp_path / 'project.json'
    path.write_text(json.dumps({'_via_settings': {}, '_via_img_metadata': {'b.png1': entry}}))
    regions = read_via(path)['b.png']
    assert [r.wheel for r in regions] == [WHEEL_FRONT, WHEEL_REAR]


@pytest.mark.parametrize('region, match', [
    (_region({'name': 'rect', 'x': 0, 'y': 0, 'width': 2, 'height': 2}, 'middle'),
     'wheel must be front or rear'),
    (_region({'name': 'point', 'cx': 1, 'cy': 1}), "unsupported shape 'point'"),
    (_region({'name': 'ellipse', 'cx': 1, 'cy': 1, 'rx': 2}), "lacks 'ry'"),
    (_region({'name': 'circle', 'cx': 1, 'cy': 1, 'r': 'x'}), 'r must be a finite number'),
    (_region({'name': 'polygon', 'all_points_x': [1, 2], 'all_points_y': [1]}), 'equal'),
])
def test_bad_regions_name_file_image_and_region(tmp_path: Path, region, match) -> None:
    path = tmp_path / 'via.json'
    path.write_text(json.dumps({'c.png9': {'filename': 'c.png', 'size': 9,
                                           'regions': [_region({'name': 'rect', 'x': 0, 'y': 0,
                                                                'width': 1, 'height': 1}),
                                                       region]}}))
    with pytest.raises(ValueError, match=match) as info:
        read_via(path)
    assert f'{path}: c.png: region 1' in str(info.value)


def test_write_merges_and_round_trips_ellipses(tmp_path: Path) -> None:
    path = tmp_path / 'via' / 'train' / 'via_region_data.json'
    e = Ellipse(40.5, 30.25, 12.0, 7.5, 0.3)
    write_via(path, {'x.png': ViaImage(10, [ViaRegion.from_ellipse(e, WHEEL_FRONT)])})
    write_via(path, {'y.png': ViaImage(20, [ViaRegion((1, 2, 3, 4), WHEEL_REAR)])})
    # Rewriting x.png replaces its entry instead of adding a second one.
    write_via(path, {'x.png': ViaImage(11, [ViaRegion.from_ellipse(e, WHEEL_REAR)])})
    data = json.loads(path.read_text())
    assert sorted(data) == ['x.png11', 'y.png20']
    back = read_via(path)
    assert back['x.png'][0].ellipse == e and back['x.png'][0].wheel == WHEEL_REAR
    assert back['y.png'][0].box == (1, 2, 3, 4) and back['y.png'][0].shape == 'rect'
    assert data['x.png11']['regions'][0]['shape_attributes']['name'] == 'ellipse'


def test_missing_file_is_named(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError, match='none.json'):
        read_via(tmp_path / 'none.json')
