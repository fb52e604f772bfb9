"""Latency and throughput of the running graph on TDCB-size frames.

A source node publishes rendered frames at a fixed rate stamped with the current time; probes record
when /cyclist/wheels, /cyclist/ellipses and /cyclist/collision_warnings arrive for each stamp. The
stages are: detector = wheels - stamp (incl. image transport), fitter = ellipses - wheels,
predictor = warnings - ellipses; end to end = warnings - stamp.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass, field
import os
from pathlib import Path
import subprocess
import sys
import tempfile
import time

import numpy as np

from cyclist_state_ros.graph import (NodeGraph, graph_environment, spin_in_background,
                                     wait_for_graph)

STAGE_TOPICS = {'detector': '/cyclist/wheels', 'fitter': '/cyclist/ellipses',
                'predictor': '/cyclist/collision_warnings'}


@dataclass
class BenchResult:
    rate_hz: float
    frames: int
    width: int
    height: int
    latency_median_ms: float
    latency_p99_ms: float
    dropped_frames: int
    throughput_hz: float
    stages: dict[str, float] = field(default_factory=dict)
    stages_p99: dict[str, float] = field(default_factory=dict)
    cpu_percent: dict[str, float] = field(default_factory=dict)
    machine: str = ''
    per_frame_ms: list[float] = field(default_factory=list)  # nan: dropped
    missing_by_stage: dict[str, int] = field(default_factory=dict)  # frames without that output
    publish_ms_max: float = 0.0  # longest publish() of a frame by the source (blocking shows here)
    node_diagnostics: dict[str, dict[str, str]] = field(default_factory=dict)  # last /diagnostics


@dataclass
class BenchFrames:
    images: list[np.ndarray]
    camera: object
    ego_speed: float


def render_bench_frames(width: int, height: int, count: int, work_dir: Path) -> BenchFrames:
    """Frames of a multi-cyclist scenario from the project's renderer."""
    from cyclist_state_ros.data import tdcb
    from cyclist_state_ros.data.groundtruth import ground_truth_path, read_ground_truth

    root = work_dir / 'bench_frames'
    cmd = [sys.executable, '-m', 'cyclist_state_ros.cli', 'synth', '--scenario', 'multi',
           '--frames', str(count), '--fps', '10', '--seed', '11', '--out', str(root),
           '--split', 'test', '--width', str(width), '--height', str(height)]
    res = subprocess.run(cmd, capture_output=True, text=True)
    if res.returncode != 0:
        raise RuntimeError(f'rendering benchmark frames failed: {res.stderr[-2000:]}')
    sequence = tdcb.list_sequences(root, 'test')[0]
    frames = tdcb.list_frames(root, 'test', sequence)
    images = [tdcb.read_image(tdcb.tdcb_path(root, 'leftImg8bit', 'test', sequence, f))
              for f in frames]
    camera = tdcb.read_camera(tdcb.tdcb_path(root, 'camera', 'test', sequence, frames[0]),
                              width, height)
    truth = read_ground_truth(ground_truth_path(root, 'test', sequence))
    return BenchFrames(images, camera, truth.frames[0].ego.speed)


def _cpu_seconds(pid: int) -> float:
    fields = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


def machine_description() -> str:
    model = ''
    try:
        for line in Path('/proc/cpuinfo').read_text().splitlines():
            if line.startswith('model name'):
                model = line.split(':', 1)[1].strip()
                break
    except OSError:
        pass
    return f'{os.cpu_count()} cores, {model}'.strip(', ')


def run_bench(rate_hz: float, n_frames: int, width: int = 2048, height: int = 1024,
              warmup: int = 5, log_dir: Path | None = None, params: Path | None = None,
              progress=None) -> BenchResult:
    if not 0 < rate_hz <= 100:
        raise ValueError(f'--rate must be in (0, 100] Hz, got {rate_hz}')
    if n_frames < 1:
        raise ValueError(f'--frames must be >= 1, got {n_frames}')
    os.environ.update(graph_environment())
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    import threading

    from cyclist_state_msgs.msg import (CollisionWarningArray, WheelDetectionArray,
                                        WheelEllipseArray)
    from cyclist_state_ros import conversions
    from cyclist_state_ros.nodes.common import array_to_image_msg, image_publisher_qos
    from nav_msgs.msg import Odometry
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import CameraInfo, Image

    work = Path(tempfile.mkdtemp(prefix='cyclist-state-bench-'))
    source = render_bench_frames(width, height, min(20, n_frames + warmup), work)
    arrivals: dict[str, dict[int, float]] = {s: {} for s in STAGE_TOPICS}
    rclpy.init()
    graph = NodeGraph(log_dir or work / 'logs', params)
    node = rclpy.create_node('cyclist_state_bench')
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    stop = threading.Event()
    try:
        graph.start()
        reliable = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
        # Like a camera driver: reliable, shallow. Each queued 6 MB frame holds shared memory.
        image_pub = node.create_publisher(Image, '/camera/image_raw', image_publisher_qos())
        info_pub = node.create_publisher(CameraInfo, '/camera/camera_info', reliable)
        odom_pub = node.create_publisher(Odometry, '/vehicle/odometry', reliable)
        for stage, (topic, cls) in zip(STAGE_TOPICS, [
                ('/cyclist/wheels', WheelDetectionArray), ('/cyclist/ellipses', WheelEllipseArray),
                ('/cyclist/collision_warnings', CollisionWarningArray)]):
            node.create_subscription(
                cls, topic, lambda m, s=stage: arrivals[s].setdefault(
                    conversions.stamp_to_ns(m.header.stamp), time.time()), reliable)
        node_diagnostics: dict[str, dict[str, str]] = {}
        from diagnostic_msgs.msg import DiagnosticArray
        node.create_subscription(
            DiagnosticArray, '/diagnostics',
            lambda m: node_diagnostics.update({st.name.split(':')[0]: {kv.key: kv.value
                                                                      for kv in st.values}
                                               for st in m.status}), 20)
        spin_in_background(executor, stop)
        pending = wait_for_graph([
            ('2 image subscribers', lambda: image_pub.get_subscription_count() >= 2),
            ('camera_info subscriber', lambda: info_pub.get_subscription_count() >= 1),
            ('warnings publisher', lambda: node.count_publishers('/cyclist/collision_warnings') > 0),
        ], graph, 120.0)
        if pending:
            raise RuntimeError(f'graph not ready: {", ".join(pending)} (logs in {graph.log_dir})')

        def publish(i: int) -> int:
            stamp = time.time_ns()
            header = conversions.make_header(stamp, conversions.CAMERA_FRAME)
            info_pub.publish(conversions.camera_to_camera_info(source.camera, header))
            odom_pub.publish(conversions.ego_motion_to_odometry(header, source.ego_speed, 0.0))
            image_pub.publish(array_to_image_msg(source.images[i % len(source.images)], header))
            return stamp

        period = 1.0 / rate_hz
        # Warm-up (not measured): frames until `warmup` have come back through the whole graph,
        # so models are warm and every link is matched in both directions.
        returned, i = 0, 0
        deadline = time.monotonic() + 120
        while returned < warmup:
            if time.monotonic() > deadline:
                raise RuntimeError(f'no warnings came back for warm-up frames '
                                   f'(logs in {graph.log_dir})')
            stamp = publish(i)
            i += 1
            until = time.monotonic() + 1.0
            while stamp not in arrivals['predictor'] and time.monotonic() < until:
                time.sleep(0.01)
            returned += stamp in arrivals['predictor']
        cpu_start = {n: _cpu_seconds(p.process.pid) for n, p in graph.nodes.items()}
        wall_start = time.monotonic()
        stamps = []
        publish_ms: list[float] = []
        next_due = time.monotonic()
        for i in range(n_frames):
            while (delay := next_due - time.monotonic()) > 0:
                time.sleep(delay)
            t_pub = time.monotonic()
            stamps.append(publish(i))
            publish_ms.append((time.monotonic() - t_pub) * 1e3)
            next_due += period
            if progress is not None:
                progress(1)
        deadline = time.monotonic() + 5.0
        while (time.monotonic() < deadline
               and not all(s in arrivals['predictor'] for s in stamps)):
            time.sleep(0.02)
        wall = time.monotonic() - wall_start
        time.sleep(1.2)  # nodes report /diagnostics once a second: let the last report in
        cpu = {n: 100.0 * (_cpu_seconds(p.process.pid) - cpu_start[n]) / wall
               for n, p in graph.nodes.items() if p.alive}
        dead = [n.name for n in graph.dead_nodes()]
        if dead:
            raise RuntimeError(f'nodes died during the benchmark: {dead} (logs in {graph.log_dir})')
    finally:
        stop.set()
        graph.stop()
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()

    done = [s for s in stamps if s in arrivals['predictor']]
    e2e = np.array([(arrivals['predictor'][s] - s / 1e9) * 1e3 for s in done]) \
        if done else np.array([np.nan])
    stage_ms: dict[str, np.ndarray] = {}
    prev = None
    for stage in STAGE_TOPICS:
        vals = [(arrivals[stage][s] - (arrivals[prev][s] if prev else s / 1e9)) * 1e3
                for s in done if s in arrivals[stage] and (prev is None or s in arrivals[prev])]
        stage_ms[stage] = np.array(vals) if vals else np.array([np.nan])
        prev = stage
    span = (max(arrivals['predictor'][s] for s in done) - min(
        arrivals['predictor'][s] for s in done)) if len(done) > 1 else 0.0
    return BenchResult(
        rate_hz=rate_hz, frames=n_frames, width=width, height=height,
        latency_median_ms=float(np.median(e2e)), latency_p99_ms=float(np.percentile(e2e, 99)),
        dropped_frames=n_frames - len(done),
        throughput_hz=(len(done) - 1) / span if span > 0 else 0.0,
        stages={k: float(np.median(v)) for k, v in stage_ms.items()},
        stages_p99={k: float(np.percentile(v, 99)) for k, v in stage_ms.items()},
        cpu_percent=cpu, machine=machine_description(),
        publish_ms_max=float(max(publish_ms)), node_diagnostics=node_diagnostics,
        missing_by_stage={k: sum(1 for s in stamps if s not in v) for k, v in arrivals.items()},
        per_frame_ms=[round((arrivals['predictor'][s] - s / 1e9) * 1e3, 1)
                      if s in arrivals['predictor'] else float('nan') for s in stamps])


def result_dict(result: BenchResult) -> dict:
    return asdict(result)
