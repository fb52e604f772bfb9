"""What every node here shares: image conversion with validation, declared parameters with ranges,
QoS with incompatibility reports, diagnostics, and a clean main().
"""
from __future__ import annotations

from collections import Counter, deque
from contextlib import contextmanager
import faulthandler
import signal
import sys
import threading
import time
from typing import Callable, Iterator, Type

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
import numpy as np
import rclpy
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.event_handler import PublisherEventCallbacks, SubscriptionEventCallbacks
from rclpy.executors import ExternalShutdownException
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.qos import (HistoryPolicy, QoSProfile, ReliabilityPolicy, qos_profile_sensor_data)
from sensor_msgs.msg import Image
from std_msgs.msg import Header

from cyclist_state_ros.core.camera import tdcb_default_camera
from cyclist_state_ros.graph import STACK_DUMP_SIGNAL

IMAGE_ENCODINGS = {'bgr8': 3, 'rgb8': 3, 'mono8': 1}


class ImageFormatError(ValueError):
    """An Image message that cannot be read as bgr8, rgb8 or mono8 as it claims."""


def image_msg_to_array(msg: Image) -> np.ndarray:
    """Image message -> HxWx3 BGR uint8 or HxW mono uint8 (a copy-free view where possible).

    rgb8 is converted to BGR so core code sees one colour order. Raises ImageFormatError naming
    the bad field for unknown encodings, zero sizes, a step too small or data shorter than
    height * step.
    """
    channels = IMAGE_ENCODINGS.get(msg.encoding)
    if channels is None:
        raise ImageFormatError(f"unsupported image encoding '{msg.encoding}' "
                               f"(expected one of {', '.join(IMAGE_ENCODINGS)})")
    if msg.width == 0 or msg.height == 0:
        raise ImageFormatError(f'image has zero size {msg.width}x{msg.height}')
    row_bytes = msg.width * channels
    if msg.step < row_bytes:
        raise ImageFormatError(f'image step {msg.step} < width*channels {row_bytes} '
                               f'for {msg.encoding} {msg.width}x{msg.height}')
    need = msg.height * msg.step
    data = msg.data
    if len(data) < need:
        raise ImageFormatError(f'image data has {len(data)} bytes, height*step needs {need}')
    buf = np.frombuffer(data, dtype=np.uint8, count=need).reshape(msg.height, msg.step)
    buf = buf[:, :row_bytes]
    if channels == 1:
        return buf
    image = buf.reshape(msg.height, msg.width, 3)
    return image[:, :, ::-1] if msg.encoding == 'rgb8' else image


def array_to_image_msg(image: np.ndarray, header: Header, encoding: str = 'bgr8') -> Image:
    """HxWx3 (bgr8/rgb8) or HxW (mono8) uint8 array -> Image message."""
    image = np.ascontiguousarray(image, dtype=np.uint8)
    channels = IMAGE_ENCODINGS.get(encoding)
    if channels is None:
        raise ImageFormatError(f"unsupported image encoding '{encoding}'")
    if (channels == 1) != (image.ndim == 2) or (channels == 3 and image.shape[2] != 3):
        raise ImageFormatError(f'array of shape {image.shape} does not fit encoding {encoding}')
    msg = Image(header=header, height=image.shape[0], width=image.shape[1], encoding=encoding,
                is_bigendian=0, step=image.shape[1] * channels)
    msg.data = image.tobytes()
    return msg


# --- parameters -----------------------------------------------------------------------------

def declare_float(node: Node, name: str, default: float, low: float, high: float,
                  description: str, read_only: bool = False) -> float:
    descriptor = ParameterDescriptor(
        description=description, read_only=read_only,
        floating_point_range=[FloatingPointRange(from_value=float(low), to_value=float(high),
                                                 step=0.0)])
    return float(node.declare_parameter(name, float(default), descriptor).value)


def declare_int(node: Node, name: str, default: int, low: int, high: int, description: str,
                read_only: bool = False) -> int:
    descriptor = ParameterDescriptor(
        description=description, read_only=read_only,
        integer_range=[IntegerRange(from_value=int(low), to_value=int(high), step=1)])
    return int(node.declare_parameter(name, int(default), descriptor).value)


def declare_str(node: Node, name: str, default: str, description: str,
                choices: tuple[str, ...] = (), read_only: bool = False) -> str:
    text = description + (f" (one of: {', '.join(choices)})" if choices else '')
    descriptor = ParameterDescriptor(description=text, read_only=read_only,
                                     additional_constraints=', '.join(choices))
    value = str(node.declare_parameter(name, default, descriptor).value)
    if choices and value not in choices:
        raise ValueError(f"parameter '{name}' is '{value}', expected one of {', '.join(choices)}")
    return value


def declare_bool(node: Node, name: str, default: bool, description: str,
                 read_only: bool = False) -> bool:
    descriptor = ParameterDescriptor(description=description, read_only=read_only)
    return bool(node.declare_parameter(name, bool(default), descriptor).value)


def declare_camera_mounting(node: Node) -> dict[str, float]:
    """camera.{x,y,z,yaw,pitch,roll}: where the camera sits in base_link (TDCB left camera by
    default), as keyword arguments of conversions.camera_info_to_camera."""
    mount = tdcb_default_camera()
    return {
        'x': declare_float(node, 'camera.x', mount.x, -5.0, 10.0, 'camera x in base_link (m)'),
        'y': declare_float(node, 'camera.y', mount.y, -3.0, 3.0, 'camera y in base_link (m)'),
        'z': declare_float(node, 'camera.z', mount.z, 0.2, 5.0, 'camera height (m)'),
        'yaw': declare_float(node, 'camera.yaw', mount.yaw, -0.5, 0.5,
                             'camera yaw, positive turns left (rad)'),
        'pitch': declare_float(node, 'camera.pitch', mount.pitch, -0.5, 0.5,
                               'camera pitch, positive looks down (rad)'),
        'roll': declare_float(node, 'camera.roll', mount.roll, -0.5, 0.5, 'camera roll (rad)')}


# --- QoS ------------------------------------------------------------------------------------

RELIABILITY_CHOICES = ('best_effort', 'reliable')


def image_qos(reliability: str, depth: int = 2) -> QoSProfile:
    """Subscriber QoS for images. best_effort (REP-2003 sensor data) matches any publisher."""
    if reliability not in RELIABILITY_CHOICES:
        raise ValueError(f"image reliability '{reliability}' is not one of {RELIABILITY_CHOICES}")
    profile = QoSProfile(depth=depth, history=HistoryPolicy.KEEP_LAST,
                         reliability=qos_profile_sensor_data.reliability)
    if reliability == 'reliable':
        profile.reliability = ReliabilityPolicy.RELIABLE
    return profile


def image_publisher_qos(depth: int = 2) -> QoSProfile:
    """How our players publish images, like a camera driver (REP-2003): reliable, shallow.

    Every queued frame keeps a buffer in the Fast DDS shared-memory segment (6 MB at 2048x1024),
    so a deep history fills the segment and stalls the publisher.
    """
    return QoSProfile(depth=depth, history=HistoryPolicy.KEEP_LAST,
                      reliability=ReliabilityPolicy.RELIABLE)


def result_qos(depth: int = 10) -> QoSProfile:
    """Publisher/subscriber QoS for our small result arrays: reliable, volatile."""
    return QoSProfile(depth=depth, history=HistoryPolicy.KEEP_LAST,
                      reliability=ReliabilityPolicy.RELIABLE)


def _incompatible_qos_reporter(node: Node, topic: str, role: str) -> Callable:
    def report(event) -> None:
        node.get_logger().error(
            f"QoS incompatible on '{topic}' ({role}): policy {event.last_policy_kind.name} "
            f'differs from a matching {"publisher" if role == "subscription" else "subscriber"}'
            ' (e.g. a best-effort camera driver and a reliable subscriber); no data will flow. '
            'Set the image_reliability parameter to best_effort.')
        node.qos_incompatibilities[topic] += 1
    return report


def subscription_events(node: Node, topic: str) -> SubscriptionEventCallbacks:
    """Event callbacks that report QoS incompatibility on a subscription by name."""
    return SubscriptionEventCallbacks(
        incompatible_qos=_incompatible_qos_reporter(node, topic, 'subscription'))


def publisher_events(node: Node, topic: str) -> PublisherEventCallbacks:
    return PublisherEventCallbacks(
        incompatible_qos=_incompatible_qos_reporter(node, topic, 'publisher'))


# --- diagnostics ----------------------------------------------------------------------------

class StageDiagnostics:
    """Per-node rate, latency and error counts, published on /diagnostics once a second."""

    def __init__(self, node: Node, stage: str, window: int = 200) -> None:
        self._node = node
        self._stage = stage
        self._durations_ms: deque[float] = deque(maxlen=window)
        self._stamps: deque[float] = deque(maxlen=window)
        self.processed = 0
        self.errors: Counter[str] = Counter()
        if not hasattr(node, 'qos_incompatibilities'):
            node.qos_incompatibilities = Counter()
        self._pub = node.create_publisher(DiagnosticArray, '/diagnostics', 10)
        self._timer = node.create_timer(1.0, self.publish)

    def record(self, duration_ms: float) -> None:
        self.processed += 1
        self._durations_ms.append(duration_ms)
        self._stamps.append(time.monotonic())

    def count_error(self, kind: str, message: str) -> None:
        self.errors[kind] += 1
        self._node.get_logger().warning(f'{message} (skipped; {self.errors[kind]} so far)',
                                        throttle_duration_sec=2.0)

    def summary(self) -> dict[str, float]:
        durations = np.asarray(self._durations_ms) if self._durations_ms else np.zeros(1)
        span = (self._stamps[-1] - self._stamps[0]) if len(self._stamps) > 1 else 0.0
        rate = (len(self._stamps) - 1) / span if span > 0 else 0.0
        return {'rate_hz': rate, 'latency_median_ms': float(np.median(durations)),
                'latency_max_ms': float(durations.max()), 'processed': self.processed,
                'errors': sum(self.errors.values())}

    def matched_counts(self) -> dict[str, int]:
        """Matched peers per topic: 'publishers.<topic>' for each subscription of this node and
        'subscribers.<topic>' for each publisher, so a launcher can tell the graph is connected
        from the node's own side (DDS matching is not symmetric in time)."""
        counts = {f'publishers.{sub.topic_name}': sub.get_publisher_count()
                  for sub in self._node.subscriptions if sub.topic_name != '/parameter_events'}
        counts.update({f'subscribers.{pub.topic_name}': pub.get_subscription_count()
                       for pub in self._node.publishers
                       if pub.topic_name not in ('/diagnostics', '/rosout', '/parameter_events')})
        return counts

    def publish(self) -> None:
        summary = self.summary()
        status = DiagnosticStatus(name=f'{self._node.get_name()}: {self._stage}',
                                  hardware_id=self._node.get_fully_qualified_name())
        bad_qos = sum(self._node.qos_incompatibilities.values())
        if bad_qos:
            status.level, status.message = DiagnosticStatus.ERROR, 'incompatible QoS'
        elif self.errors:
            status.level, status.message = DiagnosticStatus.WARN, 'skipped bad inputs'
        else:
            status.level, status.message = DiagnosticStatus.OK, 'ok'
        values = {**summary, **{f'errors.{k}': v for k, v in self.errors.items()},
                  'qos_incompatibilities': bad_qos, **self.matched_counts()}
        status.values = [KeyValue(key=k, value=f'{v:.3f}' if isinstance(v, float) else str(v))
                         for k, v in values.items()]
        self._pub.publish(DiagnosticArray(header=Header(stamp=self._node.get_clock().now().to_msg()),
                                          status=[status]))


# --- main -----------------------------------------------------------------------------------

# A node process still shutting down this long after its spin ended exits anyway: tearing down
# DDS can block (e.g. on a peer that died with the launcher), and no node may outlive it. Half
# of the graph's own stop timeout (graph.NodeGraph.stop, 10 s): a node that hangs says where
# before its launcher kills it.
SHUTDOWN_GRACE_S = 5.0


@contextmanager
def node_session(make_node: Callable[[], Node], args: list[str] | None = None,
                 shutdown_grace_s: float | None = None) -> Iterator[Node]:
    """rclpy.init, one node, and a clean shutdown however the block ends (Ctrl-C included).

    Ctrl-C or a shutdown while the node is still being made (so before the block) is raised on
    to the caller after the same clean-up, as KeyboardInterrupt or ExternalShutdownException.
    shutdown_grace_s: the process ends that long after the block if the clean-up hangs
    (_exit_if_shutdown_hangs); None: no limit.
    """
    interrupted = False

    def note_interrupt(signum, frame):
        nonlocal interrupted
        interrupted = True
        raise KeyboardInterrupt

    # rclpy's own handler (installed by rclpy.init) chains to this one.
    main_thread = threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGINT, note_interrupt) if main_thread else None
    rclpy.init(args=args)
    node = None
    try:
        try:
            node = make_node()
        except _rclpy.RCLError:
            if rclpy.ok():
                raise
            raise ExternalShutdownException() from None  # SIGTERM shut the context meanwhile
        try:
            yield node
        except (KeyboardInterrupt, ExternalShutdownException):
            pass
        except RuntimeError:  # _rclpy.RCLError among them
            # Both are the shutdown, not a failure of the node: a callback running when SIGTERM
            # or Ctrl-C shut the context down cannot publish on it any more, and Ctrl-C landing
            # while rclpy turns a message into Python comes out of spin as "Unable to convert
            # call argument" (pybind11 swallows the KeyboardInterrupt).
            if rclpy.ok() and not interrupted:
                raise
    finally:
        if shutdown_grace_s is not None:
            _exit_if_shutdown_hangs(shutdown_grace_s)
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
        if previous is not None:
            signal.signal(signal.SIGINT, previous)


def _exit_if_shutdown_hangs(grace_s: float) -> None:
    """End the process after grace_s, writing every thread's stack to stderr first.

    faulthandler's watchdog is a C thread: it fires even when the hung call holds the GIL, as a
    blocked call into rclpy's C extension may, where a Python timer thread would wait forever.
    """
    faulthandler.dump_traceback_later(grace_s, exit=True, file=sys.stderr)


def run_node(node_cls: Type[Node], args: list[str] | None = None) -> int:
    """main() of every node (its own process): spin until Ctrl-C or external shutdown."""
    # A C-level handler as well: it writes the stacks however the main thread is stuck.
    faulthandler.register(STACK_DUMP_SIGNAL, file=sys.stderr, all_threads=True)
    try:
        with node_session(node_cls, args, shutdown_grace_s=SHUTDOWN_GRACE_S) as node:
            rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass  # stopped while the node was being made: as clean as a stopped spin
    return 0
