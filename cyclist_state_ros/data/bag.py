"""rosbag2 folders with MCAP storage: writing that survives interrupts, reading that names problems.

Writer: messages go to the .mcap file in small zstd chunks (an image closes its chunk at once), so a
process killed mid-write leaves every complete chunk readable; a clean close (also on Ctrl-C or
SIGTERM through the context manager) writes the MCAP summary and rosbag2's metadata.yaml, which
`ros2 bag play` on a real Jazzy install accepts.
Reader: rosbag2 folders or bare .mcap files; an unfinished file (no summary, no metadata.yaml) is
read up to its last complete chunk and reported as truncated.
"""
from __future__ import annotations

from dataclasses import dataclass
import importlib
from pathlib import Path
import sys
from typing import Iterator

from mcap.reader import make_reader
from mcap.stream_reader import StreamReader
from mcap.records import Channel, Message, Schema
from mcap.writer import CompressionType, Writer as McapWriter
import yaml

ROS_DISTRO = 'jazzy'
MSG_PACKAGE = 'cyclist_state_msgs'


class BagError(ValueError):
    """A bag that cannot be read or written as asked; the message names the bag."""


def message_class(msgtype: str, context: str = ''):
    """'pkg/msg/Name' -> the rclpy message class; unknown types raise BagError naming them."""
    parts = msgtype.split('/')
    if len(parts) != 3 or parts[1] != 'msg':
        raise BagError(f"{context}unknown message type '{msgtype}' (expected pkg/msg/Name)")
    try:
        return getattr(importlib.import_module(f'{parts[0]}.msg'), parts[2])
    except (ImportError, AttributeError):
        raise BagError(f"{context}unknown message type '{msgtype}': no such message "
                       'is installed') from None


def message_type_name(msg) -> str:
    """rclpy message instance or class -> 'pkg/msg/Name'."""
    cls = msg if isinstance(msg, type) else type(msg)
    return f"{cls.__module__.split('.')[0]}/msg/{cls.__name__}"


def _custom_msg_dirs() -> list[Path]:
    """Where cyclist_state_msgs' .msg files are: installed share/ first, then the source tree."""
    import os
    prefixes = [p for p in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep) if p]
    prefixes.append(sys.prefix)
    dirs = [Path(p) / 'share' / MSG_PACKAGE / 'msg' for p in prefixes]
    dirs.append(Path(__file__).resolve().parents[2] / 'msg_defs' / 'msg')
    return [d for d in dirs if d.is_dir()]


_TYPESTORE = None


def typestore():
    """rosbags typestore for Jazzy with cyclist_state_msgs registered (for definitions, hashes)."""
    global _TYPESTORE
    if _TYPESTORE is None:
        from rosbags.typesys import Stores, get_types_from_msg, get_typestore
        store = get_typestore(Stores.ROS2_JAZZY)
        dirs = _custom_msg_dirs()
        if not dirs:
            raise BagError(f'cannot find the {MSG_PACKAGE} .msg files (is the package installed?)')
        types = {}
        for path in sorted(dirs[0].glob('*.msg')):
            types.update(get_types_from_msg(path.read_text(), f'{MSG_PACKAGE}/msg/{path.stem}'))
        store.register(types)
        _TYPESTORE = store
    return _TYPESTORE


@dataclass
class BagMessage:
    topic: str
    msgtype: str
    log_time_ns: int
    data: bytes
    schema: bytes = b''  # the message definition the bag was written with

    def decode(self):
        from rclpy.serialization import deserialize_message
        cls = message_class(self.msgtype, f'topic {self.topic}: ')
        try:
            return deserialize_message(self.data, cls)
        except Exception as exc:  # rclpy raises a bare RuntimeError-like _rclpy error
            raise BagError(f'topic {self.topic}: cannot decode a {self.msgtype} message at '
                           f't={self.log_time_ns} ns ({exc}){self._definition_note()}') from None

    def _definition_note(self) -> str:
        # Only an explanation: other recorders may format an identical definition differently.
        if not self.schema or not self.msgtype.startswith(f'{MSG_PACKAGE}/'):
            return ''
        current, _ = typestore().generate_msgdef(self.msgtype, ros_version=2)
        if self.schema.decode(errors='replace').strip() == current.strip():
            return ''
        return (f'; the bag stores a different {self.msgtype} definition than the installed one '
                f'(it may have been written with an older version: convert or record it again)')


class BagWriter:
    """Write a rosbag2 folder (MCAP). Use as a context manager so interrupts still close it."""

    def __init__(self, path: Path, chunk_size: int = 256 * 1024, overwrite: bool = False) -> None:
        self.path = Path(path)
        if self.path.exists():
            if not overwrite:
                raise BagError(f'{self.path}: output bag already exists')
            import shutil
            shutil.rmtree(self.path)
        self.path.mkdir(parents=True)
        self._mcap_path = self.path / f'{self.path.name}_0.mcap'
        self._file = open(self._mcap_path, 'wb')
        self._writer = McapWriter(self._file, chunk_size=chunk_size,
                                  compression=CompressionType.ZSTD)
        self._writer.start(profile='ros2', library='cyclist_state_ros')
        self._channels: dict[str, tuple[int, str]] = {}
        self._counts: dict[str, int] = {}
        self._start_ns: int | None = None
        self._end_ns = 0
        self._closed = False

    def add_topic(self, topic: str, msgtype: str, offered_qos: str = '') -> None:
        if topic in self._channels:
            if self._channels[topic][1] != msgtype:
                raise BagError(f'{self.path}: topic {topic} already has type '
                               f'{self._channels[topic][1]}, not {msgtype}')
            return
        message_class(msgtype, f'topic {topic}: ')  # fail early on unknown types
        store = typestore()
        text, _ = store.generate_msgdef(msgtype, ros_version=2)
        schema_id = self._writer.register_schema(name=msgtype, encoding='ros2msg',
                                                 data=text.encode())
        channel_id = self._writer.register_channel(
            topic=topic, message_encoding='cdr', schema_id=schema_id,
            metadata={'offered_qos_profiles': offered_qos})
        self._channels[topic] = (channel_id, msgtype)
        self._counts[topic] = 0

    def write_raw(self, topic: str, msgtype: str, stamp_ns: int, data: bytes) -> None:
        self.add_topic(topic, msgtype)
        channel_id = self._channels[topic][0]
        self._writer.add_message(channel_id=channel_id, log_time=int(stamp_ns), data=bytes(data),
                                 publish_time=int(stamp_ns), sequence=self._counts[topic])
        self._counts[topic] += 1
        self._start_ns = stamp_ns if self._start_ns is None else min(self._start_ns, stamp_ns)
        self._end_ns = max(self._end_ns, stamp_ns)

    def write(self, topic: str, msg, stamp_ns: int) -> None:
        from rclpy.serialization import serialize_message
        self.write_raw(topic, message_type_name(msg), stamp_ns, serialize_message(msg))

    @property
    def counts(self) -> dict[str, int]:
        """Messages written so far, per topic."""
        return dict(self._counts)

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        self._writer.finish()
        self._file.close()
        self._write_metadata()

    def _write_metadata(self) -> None:
        store = typestore()
        start = self._start_ns or 0
        duration = max(0, self._end_ns - start)
        total = sum(self._counts.values())
        topics = [{'message_count': self._counts[t],
                   'topic_metadata': {'name': t, 'offered_qos_profiles': '',
                                      'serialization_format': 'cdr', 'type': mt,
                                      'type_description_hash': store.hash_rihs01(mt)}}
                  for t, (_, mt) in self._channels.items()]
        info = {'rosbag2_bagfile_information': {
            'version': 9, 'storage_identifier': 'mcap', 'ros_distro': ROS_DISTRO,
            'relative_file_paths': [self._mcap_path.name],
            'duration': {'nanoseconds': duration},
            'starting_time': {'nanoseconds_since_epoch': start},
            'message_count': total, 'topics_with_message_count': topics,
            'compression_format': '', 'compression_mode': '', 'custom_data': None,
            'files': [{'path': self._mcap_path.name, 'starting_time':
                       {'nanoseconds_since_epoch': start},
                       'duration': {'nanoseconds': duration}, 'message_count': total}]}}
        tmp = self.path / 'metadata.yaml.tmp'
        tmp.write_text(yaml.safe_dump(info, sort_keys=False))
        tmp.replace(self.path / 'metadata.yaml')

    def __enter__(self) -> 'BagWriter':
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _stream_records(file: Path) -> Iterator:
    """Records of a possibly truncated MCAP, stopping quietly at the first incomplete one."""
    with open(file, 'rb') as fh:
        reader = StreamReader(fh, skip_magic=False, emit_chunks=False)
        try:
            yield from reader.records
        except Exception:  # noqa: BLE001  mcap raises several types at a cut-off record
            return


def _mcap_files(path: Path) -> list[Path]:
    if not path.exists():
        raise FileNotFoundError(f'{path}: bag not found')
    if path.is_file():
        if path.suffix != '.mcap':
            raise BagError(f'{path}: not an MCAP file or rosbag2 folder')
        return [path]
    meta = path / 'metadata.yaml'
    if meta.is_file():
        try:
            info = yaml.safe_load(meta.read_text())['rosbag2_bagfile_information']
            storage = info.get('storage_identifier')
            if storage != 'mcap':
                raise BagError(f"{path}: storage '{storage}' is not supported (MCAP only)")
            files = [path / p for p in info['relative_file_paths']]
        except (yaml.YAMLError, KeyError, TypeError) as exc:
            raise BagError(f'{meta}: malformed rosbag2 metadata ({exc})') from None
        missing = [str(f) for f in files if not f.is_file()]
        if missing:
            raise BagError(f'{path}: metadata lists missing files {missing}')
        return files
    files = sorted(path.glob('*.mcap'))
    if not files:
        raise BagError(f'{path}: no metadata.yaml and no .mcap file: not a rosbag2 folder')
    return files


class BagReader:
    """All messages of a bag in log-time order. `truncated` tells a file was never closed."""

    def __init__(self, path: Path) -> None:
        self.path = Path(path)
        self.files = _mcap_files(self.path)
        self.truncated = False
        self.topics: dict[str, str] = {}
        self._messages: list[BagMessage] | None = None
        for f in self.files:
            self._scan_channels(f)
        if not self.topics:
            raise BagError(f'{self.path}: bag is empty (no topics)')

    def _scan_channels(self, file: Path) -> None:
        try:
            with open(file, 'rb') as fh:
                summary = make_reader(fh).get_summary()
            if summary is not None:
                for ch in summary.channels.values():
                    self.topics[ch.topic] = summary.schemas[ch.schema_id].name
                return
        except Exception:  # noqa: BLE001  an unfinished file has no footer to seek from
            pass
        self.truncated = True
        schemas: dict[int, Schema] = {}
        for record in _stream_records(file):
            if isinstance(record, Schema):
                schemas[record.id] = record
            elif isinstance(record, Channel):
                self.topics[record.topic] = (schemas[record.schema_id].name
                                             if record.schema_id in schemas else '')

    def messages(self, topics: list[str] | None = None) -> Iterator[BagMessage]:
        wanted = set(topics) if topics else None
        for file in self.files:
            yield from self._file_messages(file, wanted)

    def _file_messages(self, file: Path, wanted: set[str] | None) -> Iterator[BagMessage]:
        if not self.truncated:
            with open(file, 'rb') as fh:
                reader = make_reader(fh)
                for schema, channel, message in reader.iter_messages(
                        topics=list(wanted) if wanted else None, log_time_order=True):
                    yield BagMessage(channel.topic, schema.name, message.log_time, message.data,
                                     schema.data)
            return
        channels: dict[int, Channel] = {}
        schemas: dict[int, Schema] = {}
        pending: list[BagMessage] = []
        for record in _stream_records(file):
            if isinstance(record, Schema):
                schemas[record.id] = record
            elif isinstance(record, Channel):
                channels[record.id] = record
            elif isinstance(record, Message):
                ch = channels.get(record.channel_id)
                if ch is None or (wanted and ch.topic not in wanted):
                    continue
                schema = schemas.get(ch.schema_id)
                pending.append(BagMessage(ch.topic, schema.name if schema else '',
                                          record.log_time, record.data,
                                          schema.data if schema else b''))
        pending.sort(key=lambda m: m.log_time_ns)
        yield from pending

    def count(self) -> dict[str, int]:
        counts: dict[str, int] = {t: 0 for t in self.topics}
        for m in self.messages():
            counts[m.topic] += 1
        return counts
