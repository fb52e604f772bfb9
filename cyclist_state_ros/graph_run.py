"""One run of the whole graph: nodes as processes, a bag played into them, warnings echoed.

The run process itself holds the bag player, the warning echo and the optional recorder.
"""
from __future__ import annotations

from dataclasses import dataclass
import os
from pathlib import Path
import sys
import tempfile
import threading
import time

from cyclist_state_ros.graph import (NODE_NAMES, NodeGraph, graph_environment,
                                     spin_in_background, wait_for_graph)

INPUT_TOPICS = {'/camera/image_raw': 'sensor_msgs/msg/Image',
                '/camera/camera_info': 'sensor_msgs/msg/CameraInfo',
                '/vehicle/odometry': 'nav_msgs/msg/Odometry'}
OUTPUT_TOPICS = {'/cyclist/wheels': 'cyclist_state_msgs/msg/WheelDetectionArray',
                 '/cyclist/ellipses': 'cyclist_state_msgs/msg/WheelEllipseArray',
                 '/cyclist/states': 'cyclist_state_msgs/msg/CyclistStateArray',
                 '/cyclist/collision_warnings': 'cyclist_state_msgs/msg/CollisionWarningArray'}
DEBUG_IMAGE_TOPIC = '/cyclist/debug_image'
# Who must be connected before the first frame goes out: (topic, subscribers expected); the
# debug overlay, when it runs, reads both too.
READY_SUBSCRIBERS = (('/camera/image_raw', 2), ('/camera/camera_info', 1))


@dataclass
class RunOptions:
    bag: Path | None
    rate: float = 1.0
    record: Path | None = None
    params: Path | None = None
    log_dir: Path | None = None
    ready_timeout_s: float = 90.0
    drain_timeout_s: float = 10.0
    debug_image: bool = False       # run the debug_overlay node (/cyclist/debug_image)
    video: Path | None = None       # write the overlay to this MP4 (implies debug_image)

    def __post_init__(self) -> None:
        if self.video is not None:
            from cyclist_state_ros.data.video import check_video_path
            self.video = check_video_path(self.video)
            self.debug_image = True
        if not self.rate > 0:
            raise ValueError(f'--rate must be > 0, got {self.rate}')
        if self.params is not None and not Path(self.params).is_file():
            raise FileNotFoundError(f'{self.params}: parameter file not found')
        if self.record is not None and Path(self.record).exists():
            raise ValueError(f'{self.record}: recording bag already exists')


class NodeLinks:
    """Latest matched-peer counts each node reports on /diagnostics."""

    def __init__(self, node) -> None:
        from diagnostic_msgs.msg import DiagnosticArray
        self._node = node
        self.counts: dict[str, dict[str, int]] = {}
        self._sub = node.create_subscription(DiagnosticArray, '/diagnostics', self._on_diagnostics,
                                             20)

    def _on_diagnostics(self, msg) -> None:
        for status in msg.status:
            name = status.name.split(':', 1)[0]
            self.counts[name] = {kv.key: int(kv.value) for kv in status.values
                                 if kv.key.startswith(('publishers.', 'subscribers.'))}

    def connected(self, name: str, inputs: set[str], consumers: dict[str, int]) -> bool:
        """Every input of the node that someone provides is matched; every output has at least
        its expected consumers."""
        counts = self.counts.get(name)
        if counts is None:
            return False
        for key, value in counts.items():
            kind, topic = key.split('.', 1)
            if kind == 'publishers' and topic in inputs and value < 1:
                return False
            if kind == 'subscribers' and value < consumers.get(topic, 0):
                return False
        return True

    def close(self) -> None:
        self._node.destroy_subscription(self._sub)


def _image_rate(bag) -> float | None:
    """The camera rate of a bag (Hz), from the log times of its first frames."""
    from itertools import islice

    from cyclist_state_ros.data.video import RATE_FRAMES, frame_rate_from_stamps
    return frame_rate_from_stamps([m.log_time_ns for m in islice(
        bag.messages(['/camera/image_raw']), RATE_FRAMES)])


class GraphRun:

    def __init__(self, options: RunOptions) -> None:
        self.options = options
        self.log_dir = Path(options.log_dir or tempfile.mkdtemp(prefix='cyclist-state-run-'))
        self.last_image_stamp_ns = 0
        self.last_warning_stamp_ns = -1

    def execute(self) -> int:
        # This process joins the same shared-memory transport as the nodes.
        os.environ.update(graph_environment())
        import rclpy
        from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor

        from cyclist_state_ros.data.bag import BagReader
        from cyclist_state_ros.nodes.bag_player import BagPlayer, PlayOptions
        from cyclist_state_ros.nodes.recorder import Recorder, VideoRecorder
        from cyclist_state_ros.nodes.warning_echo import WarningEcho
        from cyclist_state_ros import conversions

        bag = BagReader(self.options.bag) if self.options.bag is not None else None
        if bag is not None and '/camera/image_raw' not in bag.topics:
            raise ValueError(f'{self.options.bag}: has no /camera/image_raw topic to run on')
        rclpy.init()
        graph = NodeGraph(self.log_dir, self.options.params)
        executor = SingleThreadedExecutor()
        nodes = []
        stop = threading.Event()
        status = 1
        try:
            graph.start(NODE_NAMES + (('debug_overlay',) if self.options.debug_image else ()))
            print(f'started {", ".join(graph.nodes)} (logs in {self.log_dir})', flush=True)

            def on_warnings(msg) -> None:
                self.last_warning_stamp_ns = max(self.last_warning_stamp_ns,
                                                 conversions.stamp_to_ns(msg.header.stamp))
            echo = WarningEcho(on_message=on_warnings)
            nodes.append(echo)
            recorder = None
            if self.options.record is not None:
                topics = {**INPUT_TOPICS, **OUTPUT_TOPICS}
                if self.options.debug_image:
                    topics[DEBUG_IMAGE_TOPIC] = 'sensor_msgs/msg/Image'
                if bag is not None:
                    topics.update({t: m for t, m in bag.topics.items()
                                   if t.startswith('/ground_truth/')})
                recorder = Recorder(self.options.record, topics)
                nodes.append(recorder)
            video = None
            if self.options.video is not None:
                video = VideoRecorder(self.options.video, DEBUG_IMAGE_TOPIC,
                                      fps=_image_rate(bag) if bag is not None else None)
                nodes.append(video)
            player = None
            if bag is not None:
                played = tuple(t for t in bag.topics
                               if t in INPUT_TOPICS or t.startswith('/ground_truth/'))
                player = BagPlayer(bag, PlayOptions(rate=self.options.rate, topics=played),
                                   node_name='cyclist_state_player')
                nodes.append(player)
            for n in nodes:
                executor.add_node(n)
            spin_in_background(executor, stop)

            if not self._wait_ready(graph, player, echo):
                return 1
            if player is None:
                print('graph ready; running on live topics (Ctrl-C to stop)', flush=True)
                while not self._report_dead(graph):
                    if not rclpy.ok():
                        raise ExternalShutdownException()  # Ctrl-C, as after play below
                    time.sleep(0.2)
                return 1
            print(f'graph ready; playing {self.options.bag} at rate {self.options.rate}',
                  flush=True)
            dead = []

            def should_stop() -> bool:
                dead.extend(graph.dead_nodes())
                return bool(dead) or not rclpy.ok()

            def on_progress(stamp_ns: int) -> None:
                self.last_image_stamp_ns = max(self.last_image_stamp_ns, stamp_ns)

            player.play(should_stop=should_stop, on_progress=on_progress)
            if not rclpy.ok():
                # Ctrl-C reached rclpy's handler (which shut the context down) but the
                # KeyboardInterrupt did not reach this thread: the same interruption.
                raise ExternalShutdownException()
            if dead:
                self._print_dead(dead)
                return 1
            # Let the last frames through the pipeline before judging the run.
            deadline = time.monotonic() + self.options.drain_timeout_s
            while ((self.last_warning_stamp_ns < self.last_image_stamp_ns
                    or (video is not None and video.last_stamp_ns < self.last_image_stamp_ns))
                   and time.monotonic() < deadline and not graph.dead_nodes()):
                time.sleep(0.05)
            if self._report_dead(graph):
                return 1
            print(f'bag done: {player.published} messages played, {echo.messages} warning '
                  f'arrays received, highest level {echo.display.max_level_seen}', flush=True)
            status = 0
        except (KeyboardInterrupt, ExternalShutdownException):
            print('interrupted: stopping every node', flush=True)
            status = 130
        finally:
            stop.set()
            codes = graph.stop()
            # A Fast DDS 2.14 teardown deadlock after the node's work (README, Nodes).
            guard_ended = [n for n in codes if graph.nodes[n].ended_by_its_shutdown_guard()]
            for name in guard_ended:
                print(f'warning: {name} did its work but hung in its DDS teardown and ended '
                      f'itself; its stacks are in {graph.nodes[name].log_path}', file=sys.stderr)
            failed = {n: c for n, c in codes.items()
                      if c not in (0, -2, 130) and n not in guard_ended}
            if failed and status == 0:
                print(f'error: nodes exited uncleanly: {failed}', file=sys.stderr)
                for name in failed:  # a node killed at stop wrote its stacks there first
                    print(f'{name} log ({graph.nodes[name].log_path}), last lines:\n'
                          f'{graph.nodes[name].log_tail(40)}', file=sys.stderr)
                status = 1
            executor.shutdown()
            for n in nodes:
                try:
                    if isinstance(n, VideoRecorder):
                        print(f'wrote {n.close()} frames to {self.options.video}', flush=True)
                    elif hasattr(n, 'close'):
                        n.close()
                except (OSError, ValueError) as exc:  # one output lost must not leak the rest
                    print(f'error: closing {n.get_name()}: {exc}', file=sys.stderr, flush=True)
                    status = status or 1
                n.destroy_node()
            rclpy.try_shutdown()
        return status

    def _wait_ready(self, graph: NodeGraph, player, echo) -> bool:
        recording = 1 if self.options.record is not None else 0
        overlay = 1 if self.options.debug_image else 0
        provided = set(player.publishers_by_topic) if player is not None else set(INPUT_TOPICS)
        provided |= set(OUTPUT_TOPICS)
        links = NodeLinks(echo)
        checks = [('a publisher of /cyclist/collision_warnings',
                   lambda: echo.count_publishers('/cyclist/collision_warnings') >= 1)]
        if player is not None:
            for topic, count in READY_SUBSCRIBERS:
                pub = player.publishers_by_topic.get(topic)
                if pub is not None:
                    count += overlay
                    checks.append((f'{count} subscribers on {topic}',
                                   lambda p=pub, c=count: p.get_subscription_count() >= c))
        # From each node's own side: every input it can get is matched, every output has its
        # consumer (+ the recorder). Reported on /diagnostics by StageDiagnostics.
        consumers = {topic: recording + overlay + (0 if topic == '/cyclist/states' else 1)
                     for topic in OUTPUT_TOPICS}
        # The overlay's image: recorded when it runs, and read by the video writer.
        consumers[DEBUG_IMAGE_TOPIC] = overlay * recording + (self.options.video is not None)
        for name in graph.nodes:
            checks.append((f'{name} connected',
                           lambda n=name: links.connected(n, provided, consumers)))
        try:
            pending = wait_for_graph(checks, graph, self.options.ready_timeout_s)
        finally:
            links.close()
        if pending:
            self._report_dead(graph)
            print(f'error: graph not ready: waiting for {", ".join(pending)} '
                  f'(node logs in {self.log_dir})', file=sys.stderr)
        return not pending

    def _report_dead(self, graph: NodeGraph) -> bool:
        dead = graph.dead_nodes()
        if dead:
            self._print_dead(dead)
        return bool(dead)

    @staticmethod
    def _print_dead(dead) -> None:
        for node in dead:
            print(f'error: node {node.name} died (exit code {node.process.returncode}); '
                  f'last log lines:\n{node.log_tail()}', file=sys.stderr, flush=True)
