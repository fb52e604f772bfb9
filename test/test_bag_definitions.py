"""A bag written with an older definition of one of our messages is named as such, not just
"cannot decode"."""
from pathlib import Path

import pytest
from mcap.writer import Writer
from rclpy.serialization import serialize_message

from cyclist_state_ros import conversions
from cyclist_state_ros.core.types import Ellipse, WheelEllipse
from cyclist_state_ros.data.bag import BagError, BagReader, typestore

MSGTYPE = 'cyclist_state_msgs/msg/WheelEllipseArray'


def write_mcap(path: Path, definition: str, data: bytes) -> None:
    with open(path, 'wb') as fh:
        writer = Writer(fh)
        writer.start(profile='ros2')
        schema = writer.register_schema(MSGTYPE, 'ros2msg', definition.encode())
        channel = writer.register_channel('/cyclist/ellipses', 'cdr', schema)
        writer.add_message(channel, log_time=1, data=data, publish_time=1)
        writer.finish()


def test_older_message_definition_is_named(tmp_path):
    header = conversions.make_header(1_000_000_000, 'camera_optical')
    msg = conversions.ellipses_to_msg(header, [WheelEllipse(Ellipse(5, 5, 4, 2, 0), 0.9, 0.1)])
    current, _ = typestore().generate_msgdef(MSGTYPE, ros_version=2)
    # The definition before WheelEllipse had cyclist_index, and a message serialised with it.
    older = '\n'.join(line for line in current.splitlines()
                      if not line.startswith('int32 cyclist_index'))
    assert older != current
    data = serialize_message(msg)
    (tmp_path / 'old').mkdir()
    write_mcap(tmp_path / 'old' / 'old.mcap', older, data[:-7])
    with pytest.raises(BagError, match='stores a different .*WheelEllipseArray definition'):
        next(BagReader(tmp_path / 'old').messages()).decode()
    # The same bytes under the current definition: still an error, without that explanation.
    (tmp_path / 'cut').mkdir()
    write_mcap(tmp_path / 'cut' / 'cut.mcap', current, data[:-7])
    with pytest.raises(BagError, match='cannot decode') as err:
        next(BagReader(tmp_path / 'cut').messages()).decode()
    assert 'different' not in str(err.value)
    (tmp_path / 'ok').mkdir()
    write_mcap(tmp_path / 'ok' / 'ok.mcap', current, data)
    back = conversions.msg_to_ellipses(next(BagReader(tmp_path / 'ok').messages()).decode())
    assert back[0].cyclist_index == -1 and back[0].ellipse.semi_major == 4
