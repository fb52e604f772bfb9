"""Drawing the debug overlay (core.overlay), joining stages by stamp, writing the overlay video."""
import math

import cv2
import numpy as np
import pytest

from cyclist_state_ros.core.camera import tdcb_default_camera
from cyclist_state_ros.core.overlay import (LEVEL_COLORS, draw_collision_overlay, draw_wheels,
                                            project_ground_points)
from cyclist_state_ros.core.stamp_sync import ExactStampJoin
from cyclist_state_ros.core.types import (LEVEL_CRITICAL, LEVEL_NONE, LEVEL_WARNING,
                                          CollisionWarning, CyclistState, Ellipse, WheelDetection,
                                          WheelEllipse)
from cyclist_state_ros.data.video import StampedVideoWriter, VideoError, frame_rate_from_stamps

CAMERA = tdcb_default_camera(1024, 512)


def pixels_of(canvas: np.ndarray, color) -> np.ndarray:
    return np.all(canvas == np.array(color, np.uint8), axis=2)


def crossing_scene(level: int):
    state = CyclistState('cyclist_7', x=12.0, y=4.0, vx=0.0, vy=-3.0, heading=-math.pi / 2,
                         speed=3.0)
    path = np.array([[12.0, 4.0 - 0.3 * k] for k in range(31)])
    warning = CollisionWarning('cyclist_7', level, 0.9, 1.3, 12.6, path, 0.1)
    return state, warning


def test_path_and_label_are_drawn_where_the_camera_sees_them_in_the_level_colour():
    state, warning = crossing_scene(LEVEL_WARNING)
    canvas = draw_collision_overlay(np.zeros((512, 1024, 3), np.uint8), [], [], [state],
                                    [warning], CAMERA)
    orange = pixels_of(canvas, LEVEL_COLORS[LEVEL_WARNING])
    # The path's middle point, projected, is on an orange line.
    u, v = project_ground_points(CAMERA, warning.predicted_path[15:16])[0]
    window = orange[int(v) - 3:int(v) + 4, int(u) - 3:int(u) + 4]
    assert window.any(), 'no path drawn at the projected path point'
    # Nothing orange far above the horizon except the label and the banner (top rows).
    assert orange[:20].any(), 'banner missing'
    assert not pixels_of(canvas, LEVEL_COLORS[LEVEL_CRITICAL])[30:].any()


def test_critical_frames_the_whole_image_and_no_camera_lists_the_cyclists():
    state, warning = crossing_scene(LEVEL_CRITICAL)
    with_camera = draw_collision_overlay(np.zeros((256, 512), np.uint8), [], [], [state],
                                         [warning], tdcb_default_camera(512, 256))
    assert with_camera.shape == (256, 512, 3)
    red = pixels_of(with_camera, LEVEL_COLORS[LEVEL_CRITICAL])
    assert red[0].all() and red[-1].all() and red[:, 0].all(), 'no red frame at CRITICAL'
    no_camera = draw_collision_overlay(np.zeros((256, 512, 3), np.uint8), [], [], [state],
                                       [warning], None)
    red = pixels_of(no_camera, LEVEL_COLORS[LEVEL_CRITICAL])
    # Listed under the banner (rows 30-80), and no path across the road below.
    assert red[35:80, 4:200].any()
    assert not red[120:250, 10:500].any()


def test_wheels_are_drawn_on_their_ellipse_and_box():
    ellipse = Ellipse(200.0, 150.0, 40.0, 20.0, 0.3)
    fitted = WheelEllipse(ellipse, support=0.9, residual=0.5, detection_index=0)
    box = WheelDetection(150, 120, 250, 180, 0.9)
    canvas = draw_wheels(np.zeros((300, 400, 3), np.uint8), [box], [fitted])
    cyan = pixels_of(canvas, (255, 255, 0)) | (canvas[:, :, 0] > 100) & (canvas[:, :, 2] < 50)
    # A perimeter point of the ellipse and the box's top edge.
    x = ellipse.center_x + ellipse.semi_major * math.cos(ellipse.angle)
    y = ellipse.center_y + ellipse.semi_major * math.sin(ellipse.angle)
    assert cyan[int(y) - 2:int(y) + 3, int(x) - 2:int(x) + 3].any()
    assert (canvas[120, 160:240] == 160).all()
    assert not canvas[150, 200].any(), 'the inside of the ellipse stays untouched'
    with pytest.raises(ValueError, match='shape'):
        draw_wheels(np.zeros((4, 4, 4), np.uint8), [], [])


def test_exact_stamp_join_completes_drops_stale_and_evicts():
    join = ExactStampJoin(3, queue_size=2)
    assert join.add(0, 100, 'image100') is None
    assert join.add(1, 100, None) is None           # None is a valid item
    assert join.add(0, 200, 'image200') is None
    assert join.add(1, 200, 'wheels200') is None
    assert join.add(2, 200, 'states200') == ('image200', 'wheels200', 'states200')
    assert join.pending() == 0 and join.dropped == 1  # 100 never completed: stale
    for stamp in (300, 400, 500):
        join.add(0, stamp, stamp)
    assert join.pending() == 2 and join.dropped == 2  # 300 evicted by the queue bound
    assert join.add(1, 500, 'w') is None and join.add(2, 500, 's') == (500, 'w', 's')
    with pytest.raises(ValueError, match='stream'):
        join.add(3, 1, 'x')
    with pytest.raises(ValueError, match='streams'):
        ExactStampJoin(1)


def read_video(path):
    video = cv2.VideoCapture(str(path))
    frames = []
    while (frame := video.read())[0]:
        frames.append(frame[1])
    return video.get(cv2.CAP_PROP_FPS), frames


def test_video_keeps_the_stream_rate_and_fills_skipped_frames(tmp_path):
    out = tmp_path / 'overlay.mp4'
    writer = StampedVideoWriter(out)
    period = 100_000_000  # 10 Hz
    # Frame 1 and frame 5 skipped by some stage: the rate still comes out at 10 Hz.
    stamps = [0, 2, 3, 4, 6, 7, 8, 9, 10, 11, 12]
    for k in stamps:
        writer.add(k * period, np.full((48, 64, 3), 20 * k, np.uint8))
    writer.add(2 * period, np.zeros((48, 64, 3), np.uint8))  # going back: ignored
    with pytest.raises(VideoError, match='size changed'):
        writer.add(13 * period, np.zeros((32, 64, 3), np.uint8))
    assert writer.close() == 13 and writer.fps == 10.0
    fps, frames = read_video(out)
    assert fps == 10.0
    expected = [20 * (k - 1 if k in (1, 5) else k) for k in range(13)]
    assert np.allclose([f.mean() for f in frames], expected, atol=4)


def test_video_with_a_given_rate_cuts_long_gaps(tmp_path):
    writer = StampedVideoWriter(tmp_path / 'cut.mp4', fps=5.0, max_gap_s=1.0)
    for t_s in (0.0, 0.2, 0.6, 30.0):  # 0.6: one frame filled; 30 s: a cut
        writer.add(int(t_s * 1e9), np.zeros((16, 16, 3), np.uint8))
    assert writer.close() == 5
    fps, frames = read_video(tmp_path / 'cut.mp4')
    assert fps == 5.0 and len(frames) == 5


def test_video_rejects_bad_outputs_and_frames(tmp_path):
    with pytest.raises(VideoError, match='.mp4'):
        StampedVideoWriter(tmp_path / 'overlay.avi')
    with pytest.raises(VideoError, match='does not exist'):
        StampedVideoWriter(tmp_path / 'missing' / 'overlay.mp4')
    with pytest.raises(VideoError, match='outside'):
        StampedVideoWriter(tmp_path / 'fast.mp4', fps=500.0)
    writer = StampedVideoWriter(tmp_path / 'one.mp4')
    with pytest.raises(VideoError, match='HxWx3'):
        writer.add(0, np.zeros((4, 4), np.uint8))
    writer.add(0, np.zeros((16, 16, 3), np.uint8))
    assert writer.close() == 1
    assert frame_rate_from_stamps([5]) is None
    assert frame_rate_from_stamps([0, 40_000_000, 120_000_000]) == 25.0


def test_top_view_draws_the_car_its_future_the_tracks_and_the_truth_where_they_are():
    from cyclist_state_ros.core.ego import EgoVehicle
    from cyclist_state_ros.core.overlay import (EGO_COLOR, EGO_FUTURE_COLOR, TopView,
                                                draw_top_view)
    view = TopView(ahead_m=50.0, behind_m=10.0, side_m=15.0, px_per_m=10.0)
    assert view.size == (300, 600)
    state = CyclistState('cyclist_3', x=20.0, y=5.0, vx=0.0, vy=-3.0, heading=-math.pi / 2,
                         speed=3.0, covariance=np.diag([1.0, 0.25, 0.1, 0.1]))
    path = np.array([[20.0, 5.0 - 0.3 * k] for k in range(31)])
    warning = CollisionWarning('cyclist_3', LEVEL_WARNING, 0.8, 1.6, 18.0, path, 0.1)
    truth = [CyclistState('true_1', x=30.0, y=-8.0, vx=0.0, vy=4.0, heading=math.pi / 2,
                          speed=4.0)]
    future = np.array([[10.0, 0.0, 0.0], [20.0, 0.0, 0.0]])
    canvas = draw_top_view(view, EgoVehicle(), [state], [warning], truth, {'true_1': 1.5},
                           'scene', 0.3, future, np.array([[35.0, 10.0]]))
    assert canvas.shape == (600, 300, 3)
    # Lines are anti-aliased: a thin one is its colour blended into the background.
    b, g, r = (canvas[..., k].astype(int) for k in range(3))
    orange = (r - b > 60) & (g - b > 30) & (r - g > 30)

    def near(mask, xy, r=3):
        (u, v), = view.to_pixels([xy])
        return mask[int(v) - r:int(v) + r + 1, int(u) - r:int(u) + r + 1].any()

    assert near(orange, (20.0, 5.0)), 'track dot missing'
    assert near(orange, (20.0, 0.5)), 'predicted path missing'
    # The 2-sd ellipse: 2 m ahead and behind the dot (x std 1 m), not 4 m.
    assert near(orange, (22.0, 5.0), 1) and near(orange, (18.0, 5.0), 1)
    assert not near(orange, (24.0, 5.0), 1)
    lo, hi = np.min(canvas, axis=2).astype(int), np.max(canvas, axis=2).astype(int)
    white = (lo > 120) & (hi - lo < 20)
    assert near(white, (30.0, -8.0 + 0.5), 1), 'truth ring missing'
    assert near(white, (30.0, -6.0), 1), 'truth motion line missing'
    assert near(pixels_of(canvas, EGO_COLOR), (1.5, 0.0)), 'car footprint missing'
    blue = (b - r > 100) & (g - r > 50)
    assert near(blue, (35.0, 10.0), 1) and not near(blue, (35.0, 10.0 + 1.0), 2), \
        'wheel point cross missing or too large'
    grey = np.all(np.abs(canvas.astype(int) - EGO_FUTURE_COLOR) <= 12, axis=2)
    assert near(grey, (10.0 + 3.7 + 0.3, 0.0), 1) and near(grey, (20.0 + 3.7 + 0.3, 0.0), 1)
    assert not pixels_of(canvas, LEVEL_COLORS[LEVEL_CRITICAL]).any()
    critical = CollisionWarning('cyclist_3', LEVEL_CRITICAL, 1.0, 0.5, 2.0, path, 0.1)
    framed = pixels_of(draw_top_view(view, EgoVehicle(), [state], [critical]),
                       LEVEL_COLORS[LEVEL_CRITICAL])
    assert framed[0].all() and framed[-1].all(), 'no red frame at CRITICAL'
    with pytest.raises(ValueError, match='px_per_m'):
        TopView(px_per_m=0.0)
