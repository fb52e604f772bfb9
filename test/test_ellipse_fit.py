"""The arc-based ellipse fitter on images with exactly known ellipses, and on bad input."""
import math

import cv2
import numpy as np
import pytest

from cyclist_state_ros.core.ellipse_fit import (EllipseFitParams, box_outline_ellipse,
                                                detect_ellipses, fit_wheel_ellipse,
                                                fit_wheel_ellipse_detailed, fit_wheel_ellipses,
                                                to_gray)
from cyclist_state_ros.core.ellipse_metrics import ellipse_overlap, read_gt_file
from cyclist_state_ros.core.ellipse_synth import render_wheel
from cyclist_state_ros.core.types import Ellipse, WheelDetection


def wheel(seed: int, **kwargs):
    return render_wheel(np.random.default_rng(seed), **kwargs)


def test_random_synthetic_wheels_are_fitted():
    rng = np.random.default_rng(123)
    hits = 0
    n = 40
    for _ in range(n):
        w = render_wheel(rng, size=int(rng.uniform(16, 160)))
        fitted = fit_wheel_ellipse(w.image, w.box)
        hits += fitted is not None and ellipse_overlap(fitted.ellipse, w.ellipse) >= 0.8
    # The benchmark measures the real rate (>= 0.95); this guards against regressions.
    assert hits >= 0.85 * n


def test_clean_wheel_is_accurate_and_well_supported():
    w = wheel(1, size=120, axis_ratio=0.7, blur_px=0, occluder=False, noise_sigma=2)
    fitted = fit_wheel_ellipse(w.image, w.box)
    assert fitted is not None
    assert ellipse_overlap(fitted.ellipse, w.ellipse) > 0.95
    assert fitted.support > 0.8
    assert 0.0 <= fitted.residual < 1.0


def test_outer_tyre_contour_not_the_rim():
    w = wheel(2, size=100, axis_ratio=0.9, blur_px=0, occluder=False, noise_sigma=2)
    fitted = fit_wheel_ellipse(w.image, w.box)
    assert fitted is not None
    # The rim sits >= 8 % inside the tyre: choosing it would cost > 0.15 overlap.
    assert ellipse_overlap(fitted.ellipse, w.ellipse) > 0.9
    assert fitted.ellipse.semi_major == pytest.approx(w.ellipse.semi_major, rel=0.04)


@pytest.mark.parametrize('seed, kwargs', [
    (3, dict(size=120, axis_ratio=0.12, blur_px=0, occluder=False)),     # edge-on
    (4, dict(size=18, axis_ratio=0.8, blur_px=0, occluder=False)),       # small: box ~20 px
    (5, dict(size=100, axis_ratio=0.6, blur_px=5, occluder=False)),      # motion blur
    (6, dict(size=100, axis_ratio=0.6, blur_px=0, occluder=True)),       # leg / frame across
])
def test_hard_wheels(seed, kwargs):
    w = wheel(seed, **kwargs)
    fitted = fit_wheel_ellipse(w.image, w.box)
    assert fitted is not None
    assert ellipse_overlap(fitted.ellipse, w.ellipse) >= 0.8


def test_box_cutting_the_wheel_and_box_partly_outside_the_image():
    w = wheel(7, size=100, axis_ratio=0.8, blur_px=0, occluder=False, noise_sigma=2)
    x0, y0, x1, y1 = w.box
    cut = (x0, y0, x1, y0 + 0.75 * (y1 - y0))              # the detector missed the bottom
    fitted = fit_wheel_ellipse(w.image, cut)
    assert fitted is not None and ellipse_overlap(fitted.ellipse, w.ellipse) >= 0.8
    # Wheel half out of the frame: a sensible ellipse or None, never an error.
    shifted = np.ascontiguousarray(w.image[:, int(w.ellipse.center_x):])
    dx = int(w.ellipse.center_x)
    result = fit_wheel_ellipse_detailed(shifted, (x0 - dx, y0, x1 - dx, y1))
    if result.ellipse is not None:
        assert result.ellipse.support <= 0.7                 # only half the perimeter is seen
    else:
        assert result.reason


def test_encodings_give_the_same_answer():
    w = wheel(8, size=80, axis_ratio=0.7, blur_px=0, occluder=False)
    bgr = w.image
    rgb = np.ascontiguousarray(bgr[:, :, ::-1])
    mono = to_gray(bgr)
    a = fit_wheel_ellipse(bgr, w.box)
    b = fit_wheel_ellipse(rgb, w.box, encoding='rgb8')
    c = fit_wheel_ellipse(mono, w.box)
    d = fit_wheel_ellipse(mono[:, :, None], w.box, encoding='mono8')
    assert a is not None and b is not None and c is not None and d is not None
    for other in (b, c, d):
        assert ellipse_overlap(a.ellipse, other.ellipse) > 0.98


def test_bad_boxes_and_images():
    w = wheel(9, size=60)
    h, wd = w.image.shape[:2]
    with pytest.raises(ValueError, match='x_max < x_min'):
        fit_wheel_ellipse(w.image, (50, 10, 40, 30))
    with pytest.raises(ValueError, match='non-finite'):
        fit_wheel_ellipse(w.image, (float('nan'), 0, 10, 10))
    with pytest.raises(ValueError, match='x_min, y_min, x_max, y_max'):
        fit_wheel_ellipse(w.image, (1, 2, 3))
    for box, why in [((10, 10, 10, 10), 'too small'),            # empty box
                     ((20, 20, 21, 21), 'too small'),            # 1 x 1
                     ((wd + 50, 0, wd + 90, 40), 'outside'),     # fully outside
                     ((-90, -90, -50, -50), 'outside')]:
        result = fit_wheel_ellipse_detailed(w.image, box)
        assert result.ellipse is None and why in result.reason
    uniform = np.full((120, 120, 3), 128, np.uint8)
    assert fit_wheel_ellipse(uniform, (10, 10, 110, 110)) is None
    assert detect_ellipses(uniform) == []
    assert detect_ellipses(np.zeros((1, 1), np.uint8)) == []
    with pytest.raises(ValueError, match='shape'):
        fit_wheel_ellipse(np.zeros((10, 10, 4), np.uint8), (0, 0, 5, 5))
    with pytest.raises(ValueError, match='dtype'):
        fit_wheel_ellipse(np.zeros((10, 10), np.float32), (0, 0, 5, 5))
    with pytest.raises(ValueError, match='encoding'):
        fit_wheel_ellipse(np.zeros((10, 10), np.uint8), (0, 0, 5, 5), encoding='bgr8')


def test_a_thin_box_no_ellipse_fits_is_reported_as_its_inscribed_ellipse():
    uniform = np.full((200, 200), 128, np.uint8)  # no edge anywhere: nothing can be fitted
    thin = WheelDetection(40.0, 30.0, 52.0, 90.0, 0.9, wheel=1, cyclist_index=2)
    out = fit_wheel_ellipses(uniform, [WheelDetection(100.0, 100.0, 160.0, 160.0, 0.9),
                                       WheelDetection(10.0, 10.0, 12.0, 22.0, 0.9),  # < 16 px
                                       thin])
    assert len(out) == 1
    boxed = out[0]
    assert boxed.from_box and boxed.support == 0.0 and math.isnan(boxed.residual)
    assert (boxed.detection_index, boxed.wheel, boxed.cyclist_index) == (2, 1, 2)
    e = boxed.ellipse
    assert (e.center_x, e.center_y, e.semi_major, e.semi_minor) == (46.0, 60.0, 30.0, 6.0)
    assert e.angle == pytest.approx(math.pi / 2)
    assert fit_wheel_ellipses(uniform, [thin], EllipseFitParams(box_fallback_max_ratio=0.0)) == []
    assert box_outline_ellipse((40.0, 30.0, 70.0, 90.0)) is None  # w / h 0.5: not edge-on
    # A box the fitter can fit keeps its fit.
    w = wheel(4, size=80, axis_ratio=0.2, blur_px=0, occluder=False)
    fitted = fit_wheel_ellipses(w.image, [w.box])
    assert len(fitted) == 1 and not fitted[0].from_box and fitted[0].support > 0.4


def test_several_boxes_keep_their_index():
    w = wheel(10, size=90, axis_ratio=0.7, blur_px=0, occluder=False)
    boxes = [WheelDetection(-500, -500, -400, -400, 0.9),     # outside: no ellipse
             WheelDetection(*w.box, score=0.8, wheel=2, cyclist_index=3)]
    out = fit_wheel_ellipses(w.image, boxes)
    assert len(out) == 1 and out[0].detection_index == 1
    assert (out[0].wheel, out[0].cyclist_index) == (2, 3)  # the detection's labels
    assert fit_wheel_ellipses(w.image, [w.box])[0].cyclist_index == -1  # a bare box: unknown
    assert ellipse_overlap(out[0].ellipse, w.ellipse) >= 0.8


def test_parameters_are_range_checked():
    with pytest.raises(ValueError, match='min_support'):
        EllipseFitParams(min_support=1.5)
    with pytest.raises(ValueError, match='work_size'):
        EllipseFitParams(work_size=8)
    assert set(EllipseFitParams.descriptions()) == set(EllipseFitParams.RANGES)


def test_full_image_finds_drawn_ellipses():
    image = np.full((240, 320), 200, np.uint8)
    truths = [Ellipse(80, 80, 50, 30, 0.3), Ellipse(220, 150, 40, 40, 0.0),
              Ellipse(230, 60, 30, 8, 2.0)]
    for e in truths:
        cv2.ellipse(image, (round(e.center_x * 16), round(e.center_y * 16)),
                    (round(e.semi_major * 16), round(e.semi_minor * 16)), math.degrees(e.angle),
                    0, 360, 60, -1, cv2.LINE_AA, 4)
    found = detect_ellipses(image)
    for t in truths:
        assert max(ellipse_overlap(f.ellipse, t) for f in found) > 0.9
    assert len(found) <= 4


def test_real_benchmark_image(shared_data):
    root = shared_data / 'ellipse_bench'
    image = cv2.imread(str(root / 'images' / '193_0094.jpg'))
    truths = read_gt_file(root / 'gt' / 'gt_193_0094.jpg.txt')
    found = detect_ellipses(image)
    balls = [t for t in truths if t.semi_major > 40]
    assert len(balls) == 6
    for t in balls:
        assert max(ellipse_overlap(f.ellipse, t) for f in found) > 0.9


def test_closed_form_eigenvectors_match_lapack():
    from cyclist_state_ros.core.ellipse_fit import _eigenvectors_3x3
    rng = np.random.default_rng(0)
    m = rng.normal(size=(200, 3, 3))
    vectors, real = _eigenvectors_3x3(m)
    values, _ = np.linalg.eig(m)
    for k in range(len(m)):
        for j in np.nonzero(real[k])[0]:
            v = vectors[k, :, j]
            lam = v @ m[k] @ v
            assert np.linalg.norm(m[k] @ v - lam * v) < 1e-8
            assert np.min(np.abs(values[k] - lam)) < 1e-8
        assert real[k].sum() == np.sum(np.abs(values[k].imag) < 1e-9)


def test_direct_least_squares_recovers_an_ellipse_from_points():
    from cyclist_state_ros.core.ellipse_fit import _design, _fit_scatter, _geometric
    truth = Ellipse(30.0, 20.0, 12.0, 5.0, 2.0)
    t = np.linspace(0, 1.2 * np.pi, 40)            # a bit over half the perimeter
    c, s = math.cos(truth.angle), math.sin(truth.angle)
    x = truth.center_x + 12 * np.cos(t) * c - 5 * np.sin(t) * s
    y = truth.center_y + 12 * np.cos(t) * s + 5 * np.sin(t) * c
    d = _design((x - 30) / 15, (y - 20) / 15)
    conic, ok = _fit_scatter((d.T @ d)[None])
    geo, ok_geo = _geometric(conic, (30.0, 20.0), 15.0)
    assert ok[0] and ok_geo[0]
    assert geo[0] == pytest.approx([30, 20, 12, 5, 2.0], abs=1e-6)


def _rim_in_tyre(road: int, tyre: int) -> tuple[np.ndarray, Ellipse]:
    """A bright rim disk inside a dark tyre ring (rim radius 0.86 x tyre) on a flat road."""
    image = np.full((140, 140), road, np.uint8)
    cv2.ellipse(image, (70, 70), (40, 52), 20, 0, 360, tyre, -1, cv2.LINE_AA)
    cv2.ellipse(image, (70, 70), (34, 45), 20, 0, 360, 200, -1, cv2.LINE_AA)
    image = cv2.GaussianBlur(image, (0, 0), 1.5)
    noise = np.random.default_rng(0).normal(0, 2, image.shape)
    image = np.clip(image + noise, 0, 255).astype(np.uint8)
    return image, Ellipse(70, 70, 52, 40, math.radians(20) + math.pi / 2)


@pytest.mark.parametrize('road, tyre', [(80, 70), (50, 40), (100, 60)])
def test_faint_tyre_edge_around_a_strong_rim_grows_the_pick(road, tyre, monkeypatch):
    from cyclist_state_ros.core import ellipse_fit
    from cyclist_state_ros.core.ellipse import ellipse_bounding_box
    image, truth = _rim_in_tyre(road, tyre)
    box = ellipse_bounding_box(truth)            # a tight detector box around the tyre
    fitted = fit_wheel_ellipse(image, box)
    assert fitted is not None and ellipse_overlap(fitted.ellipse, truth) > 0.9
    # Without the growth step the rim (overlap ~0.74) is what the arcs give for faint tyres.
    monkeypatch.setattr(ellipse_fit, 'RIM_MAX_BOX_FILL_EDGE', 0.0)
    rim = fit_wheel_ellipse(image, box)
    if (road, tyre) != (100, 60):
        assert rim is not None and ellipse_overlap(rim.ellipse, truth) < 0.8


def test_rim_in_a_loose_box_is_scaled_to_the_tyre_with_lower_support():
    # Tyre and road alike (no visible tyre edge), box much larger than the rim: the known rim /
    # tyre ratio gives the tyre, and the support says it was inferred.
    from cyclist_state_ros.core import ellipse_fit
    from cyclist_state_ros.core.ellipse import ellipse_bounding_box
    image, truth = _rim_in_tyre(45, 45)
    x0, y0, x1, y1 = ellipse_bounding_box(truth)
    grow_x, grow_y = 0.12 * (x1 - x0), 0.12 * (y1 - y0)
    box = (x0 - grow_x, y0 - grow_y, x1 + grow_x, y1 + grow_y)
    fitted = fit_wheel_ellipse(image, box)
    assert fitted is not None and ellipse_overlap(fitted.ellipse, truth) > 0.85
    assert fitted.support <= ellipse_fit.RIM_INFERRED_SUPPORT


def test_box_prior_prefers_the_ellipse_that_fills_the_box():
    # A wheel outline with its left part hidden (support ~0.65) around a complete bright disk
    # (support 1) that spans about half the box: the box says which one is the wheel.
    image = np.full((160, 160), 128, np.uint8)
    cv2.ellipse(image, (80, 80), (50, 40), 0, 0, 360, 60, 3, cv2.LINE_AA)
    cv2.rectangle(image, (20, 20), (60, 140), 128, -1)
    cv2.circle(image, (90, 82), 34, 220, -1, cv2.LINE_AA)
    image = cv2.GaussianBlur(image, (0, 0), 1.0)
    truth = Ellipse(80, 80, 51.5, 41.5, 0.0)
    fitted = fit_wheel_ellipse(image, (80 - 51.5, 80 - 41.5, 80 + 51.5, 80 + 41.5))
    assert fitted is not None and ellipse_overlap(fitted.ellipse, truth) > 0.9
    assert fitted.support < 0.8


def test_partial_edge_on_pick_is_lengthened_to_the_box():
    from cyclist_state_ros.core import ellipse_fit
    from cyclist_state_ros.core.ellipse import ellipse_bounding_box
    lean = math.pi / 2 + 0.1
    truth = Ellipse(40.0, 80.0, 60.0, 8.0, lean)
    x0, y0, x1, y1 = ellipse_bounding_box(truth)
    box = np.array([x0, y0, x1, y1])                     # tight around the tyre
    # The lower 60 % of the tyre only: same width, lean and centre line, centre moved down.
    partial = np.array([40.0 + 24.0 * math.cos(lean), 80.0 + 24.0 * math.sin(lean), 36.0, 8.0,
                        lean])
    grown = ellipse_fit._stretch_to_box(partial, box)
    assert grown is not None
    geo, span = grown
    assert 0.55 < span < 0.7
    assert ellipse_overlap(Ellipse(*geo), truth) > 0.95
    # A pick that already spans the box, and a side-on one, stay as they are.
    assert ellipse_fit._stretch_to_box(np.array([40.0, 80.0, 60.0, 8.0, lean]), box) is None
    assert ellipse_fit._stretch_to_box(np.array([40.0, 80.0, 30.0, 20.0, lean]), box) is None


def test_ellipse_much_larger_than_the_box_is_not_taken(monkeypatch):
    # A larger concentric dark ring (a shadow, say) 30 % outside the box: the concentric-tyre
    # rule would take it; the box says the wheel is the inner one.
    from cyclist_state_ros.core import ellipse_fit
    image = np.full((200, 200), 128, np.uint8)
    cv2.ellipse(image, (100, 100), (40, 32), 0, 0, 360, 60, 3, cv2.LINE_AA)
    cv2.ellipse(image, (100, 100), (54, 44), 0, 0, 360, 30, 3, cv2.LINE_AA)
    image = cv2.GaussianBlur(image, (0, 0), 1.0)
    truth = Ellipse(100, 100, 41.5, 33.5, 0.0)
    box = (100 - 41.5, 100 - 33.5, 100 + 41.5, 100 + 33.5)
    fitted = fit_wheel_ellipse(image, box)
    assert fitted is not None and ellipse_overlap(fitted.ellipse, truth) > 0.9
    monkeypatch.setattr(ellipse_fit, 'MAX_BOX_OVERSHOOT', 10.0)
    unbounded = fit_wheel_ellipse(image, box)
    assert unbounded is not None and ellipse_overlap(unbounded.ellipse, truth) < 0.8


def test_junction_table_matches_counting_runs_around_the_ring():
    from cyclist_state_ros.core.ellipse_fit import _junctions
    rng = np.random.default_rng(7)
    for density in (0.1, 0.3, 0.6):
        mask = (rng.random((23, 31)) < density).astype(np.uint8)
        p = np.pad(mask, 1)
        h, w = mask.shape
        ring = [p[0:h, 1:w + 1], p[0:h, 2:w + 2], p[1:h + 1, 2:w + 2], p[2:h + 2, 2:w + 2],
                p[2:h + 2, 1:w + 1], p[2:h + 2, 0:w], p[1:h + 1, 0:w], p[0:h, 0:w]]
        runs = sum(((ring[k] == 0) & (ring[(k + 1) % 8] > 0)).astype(int) for k in range(8))
        assert np.array_equal(_junctions(mask), (runs >= 3) & (mask > 0))


def test_support_maps_are_edges_of_neighbouring_bins_dilated():
    """Bit k of a pixel's word: an edge of bin k-1..k+1 within 1 px; the box family's wider
    maps dilate the words as cv2 dilates each bit's map (nothing leaks past the border)."""
    from cyclist_state_ros.core.ellipse_fit import _N_BINS, _dilate_bits, _edges
    w = wheel(11, size=60, axis_ratio=0.5, blur_px=0, occluder=True)
    e = _edges(to_gray(w.image), EllipseFitParams())
    wide = _dilate_bits(e.support_maps, 3)
    for k in range(_N_BINS):
        near = np.isin(e.orient_bin, [(k - 1) % _N_BINS, k, (k + 1) % _N_BINS]) & (e.edges > 0)
        bit = cv2.dilate(near.astype(np.uint8), np.ones((3, 3), np.uint8))
        assert np.array_equal((e.support_maps >> k) & 1, bit)
        assert np.array_equal((wide >> k) & 1, cv2.dilate(bit, np.ones((7, 7), np.uint8)))


def test_turned_frame_keeps_the_sides_of_an_upright_thin_ellipse_whole():
    """In the image frame the sign split cuts an upright edge-on ellipse at its left and right
    points, mid-side (and noise on sign(Gy) crumbles the sides further); in the 45-degree frame
    each side is one arc from tip to tip."""
    from cyclist_state_ros.core.ellipse_fit import _arcs, _edges
    image = np.full((200, 80), 200, np.uint8)
    cv2.ellipse(image, (40 * 16, 100 * 16), (80 * 16, 9 * 16), 90.0, 0, 360, 40, -1,
                cv2.LINE_AA, 4)
    rng = np.random.default_rng(0)
    image = np.clip(image + rng.normal(0, 3, image.shape), 0, 255).astype(np.uint8)
    params = EllipseFitParams()
    e = _edges(image, params)
    straight, turned = _arcs(e, params), _arcs(e, params, diagonal=True)
    assert turned.length.max() > 1.5 * straight.length.max()
    # Turned-frame bounds are in rotated coordinates: a side from tip to tip (160 px tall)
    # spans about 2 x 160 / sqrt 2 in u + v.
    longest = int(np.argmax(turned.length))
    u0, v0, u1, v1 = turned.bbox[longest]
    assert (u1 - u0) + (v1 - v0) > 200


def test_edge_on_wheel_in_a_thin_box_is_fitted_tightly():
    w = wheel(21, size=90, axis_ratio=0.1, blur_px=0, occluder=False, noise_sigma=3)
    fitted = fit_wheel_ellipse(w.image, w.box)
    assert fitted is not None
    assert ellipse_overlap(fitted.ellipse, w.ellipse) >= 0.8


def test_faint_tyre_matching_the_box_needs_less_support(monkeypatch):
    # A tyre whose edge shows on 4 x 30 degrees only (support ~0.4 < min_support 0.45), in a
    # box that fits it: taken because its bounds match the box; not taken without that rule.
    from cyclist_state_ros.core import ellipse_fit
    image = np.full((200, 200), 128, np.uint8)
    for k in range(4):
        middle = 45 + 90 * k
        cv2.ellipse(image, (100 * 16, 100 * 16), (40 * 16, 30 * 16), 0, middle - 15,
                    middle + 15, 70, 3, cv2.LINE_AA, 4)
    image = cv2.GaussianBlur(image, (0, 0), 1.0)
    truth = Ellipse(100, 100, 41.5, 31.5, 0.0)
    box = (100 - 41.5, 100 - 31.5, 100 + 41.5, 100 + 31.5)
    fitted = fit_wheel_ellipse(image, box)
    assert fitted is not None and ellipse_overlap(fitted.ellipse, truth) > 0.9
    assert fitted.support < EllipseFitParams().min_support
    monkeypatch.setattr(ellipse_fit, 'BOX_MATCH_IOU', 1.01)
    refused = fit_wheel_ellipse_detailed(image, box)
    assert refused.ellipse is None and 'min_support' in refused.reason


def test_thin_box_without_a_wheel_gives_no_ellipse():
    # A detector box on empty road or on clutter (straight poles, texture) must stay "none",
    # never the box's inscribed ellipse.
    box = (20.0, 20.0, 34.0, 120.0)
    uniform = np.full((140, 60), 128, np.uint8)
    result = fit_wheel_ellipse_detailed(uniform, box)
    assert result.ellipse is None and result.reason
    rng = np.random.default_rng(5)
    clutter = np.clip(128 + rng.normal(0, 12, (140, 60)), 0, 255).astype(np.uint8)
    for x in (22, 27, 31):                                    # poles, a kerb line
        cv2.line(clutter, (x, 0), (x + 2, 139), int(rng.integers(20, 90)), 1, cv2.LINE_AA)
    cv2.line(clutter, (0, 70), (59, 75), 200, 2, cv2.LINE_AA)
    clutter = cv2.GaussianBlur(clutter, (0, 0), 1.0)
    result = fit_wheel_ellipse_detailed(clutter, box)
    assert result.ellipse is None and result.reason


def test_box_family_members_have_the_box_as_bounds():
    from cyclist_state_ros.core import ellipse_fit
    box = np.array([10.0, 20.0, 50.0, 120.0])
    family = ellipse_fit._box_family(box, min_minor=2.0, min_axis_ratio=0.08)
    assert len(family) >= 2 * (ellipse_fit.BOX_FAMILY_ANGLES // 2)
    assert len(np.unique(np.round(family, 6), axis=0)) == len(family)   # no ellipse twice
    hw, hh = ellipse_fit._half_extents(family)
    scales = sorted(ellipse_fit.BOX_FAMILY_SCALES)
    for s in scales:
        members = np.isclose(hw, 20.0 * s) & np.isclose(hh, 50.0 * s)
        assert members.sum() >= 2
    assert np.all(np.isclose(hw / 20.0, hh / 50.0))                    # one scale per member
    assert np.allclose(family[:, :2], [30.0, 70.0])
    assert np.all(family[:, 2] >= family[:, 3]) and np.all((0 <= family[:, 4])
                                                            & (family[:, 4] < math.pi))


def test_broken_faint_tyre_without_usable_arcs_is_found_from_the_box(monkeypatch):
    # A tyre drawn as 5-degree dashes with 10-degree gaps: every dash's edges are shorter than
    # min_arc_length, so the arcs give no candidate; refined from the box, the family finds it.
    from cyclist_state_ros.core import ellipse_fit
    from cyclist_state_ros.core.ellipse import ellipse_bounding_box
    image = np.full((200, 200), 128, np.uint8)
    for start in range(0, 360, 15):
        cv2.ellipse(image, (100 * 16, 100 * 16), (40 * 16, 30 * 16), math.degrees(0.3), start,
                    start + 5, 60, 3, cv2.LINE_AA, 4)
    image = cv2.GaussianBlur(image, (0, 0), 1.0)
    rng = np.random.default_rng(0)
    image = np.clip(image + rng.normal(0, 2, image.shape), 0, 255).astype(np.uint8)
    truth = Ellipse(100, 100, 41.5, 31.5, 0.3)
    x0, y0, x1, y1 = ellipse_bounding_box(truth)
    box = (x0 - 2, y0 - 2, x1 + 2, y1 + 2)
    fitted = fit_wheel_ellipse(image, box)
    assert fitted is not None and ellipse_overlap(fitted.ellipse, truth) > 0.9
    assert fitted.support >= EllipseFitParams().min_support
    monkeypatch.setattr(ellipse_fit, 'BOX_FAMILY_BELOW', 0.0)          # no family
    assert fit_wheel_ellipse(image, box) is None


def test_thin_box_family_holds_tilted_members_with_the_box_as_bounds():
    # Inscribed ellipses of a thin box lie within a few degrees of its long axis, between the
    # angle grid's points: the family holds tilted ones to either side.
    from cyclist_state_ros.core import ellipse_fit
    box = np.array([10.0, 20.0, 26.0, 120.0])                          # w / h 0.16
    family = ellipse_fit._box_family(box, min_minor=1.0, min_axis_ratio=0.02)
    hw, hh = ellipse_fit._half_extents(family)
    assert np.all(np.isclose(hw / 8.0, hh / 50.0))                     # the box's bounds
    tilt = (family[:, 4] - math.pi / 2 + math.pi / 2) % math.pi - math.pi / 2
    largest = 0.5 * math.acos((50.0 ** 2 - 8.0 ** 2) / (50.0 ** 2 + 8.0 ** 2))
    assert (tilt > 0.5 * largest).sum() >= 2 and (tilt < -0.5 * largest).sum() >= 2
    assert np.all(np.abs(tilt) < largest)
    assert len(np.unique(np.round(family, 6), axis=0)) == len(family)


@pytest.mark.parametrize('tilt_deg, a, b', [(6, 60, 7), (8, 45, 5)])
def test_broken_leaning_edge_on_tyre_is_found_from_a_tilted_box_family_member(
        tilt_deg, a, b, monkeypatch):
    # A leaning rider's edge-on tyre drawn as 6-degree dashes every 30: no arc-based candidate,
    # and the box family's upright member is too far from it to be refined onto it.
    from cyclist_state_ros.core import ellipse_fit
    from cyclist_state_ros.core.ellipse import ellipse_bounding_box
    angle = math.radians(90 + tilt_deg)
    image = np.full((200, 100), 128, np.uint8)
    for start in range(0, 360, 30):
        cv2.ellipse(image, (50 * 16, 100 * 16), (a * 16, b * 16), math.degrees(angle), start,
                    start + 6, 60, 2, cv2.LINE_AA, 4)
    image = cv2.GaussianBlur(image, (0, 0), 1.0)
    image = np.clip(image + np.random.default_rng(0).normal(0, 2, image.shape), 0,
                    255).astype(np.uint8)
    truth = Ellipse(50, 100, a + 1, b + 1, angle)
    x0, y0, x1, y1 = ellipse_bounding_box(truth)
    box = (x0 - 1, y0 - 2, x1 + 1, y1 + 2)
    fitted = fit_wheel_ellipse(image, box)
    assert fitted is not None and ellipse_overlap(fitted.ellipse, truth) > 0.8
    monkeypatch.setattr(ellipse_fit, 'BOX_FAMILY_TILTS', ())           # the angle grid only
    assert fit_wheel_ellipse(image, box) is None


def test_normal_coverage_tells_an_ellipse_from_straight_poles():
    from cyclist_state_ros.core import ellipse_fit
    params = EllipseFitParams()
    ring = np.full((140, 60), 128, np.uint8)
    cv2.ellipse(ring, (30 * 16, 70 * 16), (50 * 16, 12 * 16), 90.0, 0, 360, 40, 2,
                cv2.LINE_AA, 4)
    poles = np.full((140, 60), 128, np.uint8)
    for x in (18, 42):                                # along the same ellipse's long sides
        cv2.line(poles, (x, 0), (x, 139), 40, 2, cv2.LINE_AA)
    row = np.array([[30.0, 70.0, 50.0, 12.0, math.pi / 2]])
    ring_cover = ellipse_fit._normal_coverage(row, ellipse_fit._edges(ring, params))[0]
    pole_cover = ellipse_fit._normal_coverage(row, ellipse_fit._edges(poles, params))[0]
    assert ring_cover == 1.0
    assert pole_cover <= 0.5 < ellipse_fit.BOX_FAMILY_MIN_COVERAGE


def test_rectangle_outline_filling_its_box_is_no_wheel():
    # A sign or window outline touches the box's inscribed ellipse on all four sides; the box
    # family must not turn that into a wheel.
    image = np.full((120, 120), 128, np.uint8)
    cv2.rectangle(image, (20, 30), (100, 90), 40, 2, cv2.LINE_AA)
    image = cv2.GaussianBlur(image, (0, 0), 1.0)
    result = fit_wheel_ellipse_detailed(image, (20, 30, 100, 90))
    assert result.ellipse is None and result.reason


# Headings along the line of sight to the wheel (bearing 0.0955 rad from the camera), both ways,
# upright and leaning (a turning rider).
@pytest.mark.parametrize('heading, lean', [(h, lean) for h in (0.0955, 0.0955 + math.pi)
                                           for lean in (0.0, 0.05, 0.1, 0.15, 0.25)])
def test_edge_on_tyre_with_tread_is_fitted_to_its_band(heading, lean, monkeypatch):
    """An edge-on tyre (a torus of the tread's width) is a band with round ends, its sides
    straight when upright and bulging a little when the bicycle leans: its ellipse (the
    outline's extents, CameraModel.project_tyre) is found, where a least-squares ellipse
    through the band comes out too long (or is refused as overshooting the box)."""
    from cyclist_state_ros.core.camera import tdcb_default_camera
    from cyclist_state_ros.core.ellipse import ellipse_bounding_box
    from cyclist_state_ros.data.synth.bicycle import BicyclePose, bicycle_primitives
    from cyclist_state_ros.data.synth.primitives import TYRE, project_primitive, rasterize
    from cyclist_state_ros.data.synth.scenarios import sample_bicycle
    import cyclist_state_ros.core.ellipse_fit as ellipse_fit
    cam = tdcb_default_camera(1024, 512)
    bike = sample_bicycle(np.random.default_rng(3))
    pose = BicyclePose(rear_x=9.0, rear_y=0.8, heading=heading, steer=0.0, wheel_angle=0.4,
                       crank_angle=1.0, lean=lean)
    prims, wheels = bicycle_primitives(bike, pose, 0, 1.0, 96)
    wheel = wheels[0]
    tyre = next(p for p in prims if p.part == TYRE and p.wheel_key == wheel.key)
    image = np.full((cam.height, cam.width, 3), 170, np.uint8)
    rasterize(image, project_primitive(cam, tyre))
    image = cv2.GaussianBlur(image, (0, 0), 0.7)
    truth = cam.project_tyre(wheel.center, wheel.normal, wheel.radius, wheel.tread_width)
    assert truth.semi_minor / truth.semi_major < 0.2
    x0, y0, x1, y1 = ellipse_bounding_box(truth)
    box = (x0 - 2, y0 - 3, x1 + 2, y1 + 3)
    fitted = fit_wheel_ellipse(image, box)
    assert fitted is not None
    assert ellipse_overlap(fitted.ellipse, truth) > 0.85
    # Its ends are the tube's round caps: within 0.45 px (0.25-0.6 px short when an end pixel
    # off the axis was taken to lie at the cap's apex).
    assert fitted.ellipse.semi_major == pytest.approx(truth.semi_major, abs=0.45)
    assert fitted.ellipse.angle == pytest.approx(truth.angle, abs=0.01)  # the lean's tilt
    monkeypatch.setattr(ellipse_fit, '_fit_tyre_outline', lambda row, e: row)
    plain = fit_wheel_ellipse(image, box)
    assert plain is None or (abs(plain.ellipse.semi_major - truth.semi_major)
                             > abs(fitted.ellipse.semi_major - truth.semi_major) + 3.0)


def _fill_ellipse(image: np.ndarray, e: Ellipse, value: int, shift: int = 4) -> None:
    s = 1 << shift
    cv2.ellipse(image, (int(round((e.center_x + 0.5) * s - 0.5)),
                        int(round((e.center_y + 0.5) * s - 0.5))),
                (int(round(e.semi_major * s)), int(round(e.semi_minor * s))),
                math.degrees(e.angle), 0, 360, value, -1, cv2.LINE_AA, shift)


@pytest.mark.parametrize('rim_ratio', [0.05, 0.1])
def test_thin_rim_grows_to_the_tyre_outline_not_a_scaled_copy(rim_ratio, monkeypatch):
    """A near-edge-on wheel whose bright rim is the strongest contour and whose dark tyre barely
    stands out from a dark road: the tyre's outline is the rim's grown by the tyre's height along
    both axes (a round cross-section), so it is much less thin than the rim. Growing it as a
    scaled copy keeps the rim's thinness and misses the tyre."""
    import cyclist_state_ros.core.ellipse_fit as ellipse_fit
    from cyclist_state_ros.core.ellipse import ellipse_bounding_box
    rim = Ellipse(100.3, 80.6, 40.0, 40.0 * rim_ratio, 1.45)
    tyre = Ellipse(100.3, 80.6, 45.0, 40.0 * rim_ratio + 5.0, 1.45)
    image = np.full((160, 200), 52, np.uint8)
    _fill_ellipse(image, tyre, 40)
    _fill_ellipse(image, rim, 200)
    image = cv2.GaussianBlur(image, (0, 0), 0.8)
    x0, y0, x1, y1 = ellipse_bounding_box(tyre)
    bw, bh = x1 - x0, y1 - y0
    box = (x0 - 0.06 * bw, y0 - 0.06 * bh, x1 + 0.06 * bw, y1 + 0.06 * bh)
    fitted = fit_wheel_ellipse(image, box)
    assert fitted is not None and ellipse_overlap(fitted.ellipse, tyre) > 0.83
    monkeypatch.setattr(ellipse_fit, '_tyre_minor', lambda a_in, b_in, a_out: b_in * a_out / a_in)
    scaled = fit_wheel_ellipse(image, box)
    assert scaled is None or ellipse_overlap(scaled.ellipse, tyre) < 0.6


@pytest.mark.parametrize('a, b', [(40.0, 2.0), (40.0, 5.0), (30.0, 25.0), (110.0, 1.1)])
def test_foot_points_are_the_nearest_points_of_the_ellipse(a, b):
    """The outline fit's distances: inside a thin ellipse the nearest point is on the near
    side, not the tip (Newton alone slides there); checked against a dense search. Points
    inside near a thin ellipse's tips are where too few Newton steps left the foot point short:
    with the 9 samples and 5 steps of before, 1 of these 3,000 points was 0.24 px too far from
    (40, 2), 15 up to 0.83 px from (110, 1.1)."""
    from cyclist_state_ros.core.ellipse_fit import _foot_points
    rng = np.random.default_rng(4)
    x, y = rng.uniform(-1.3 * a, 1.3 * a, 3000), rng.uniform(-1.5 * b - 3, 1.5 * b + 3, 3000)
    qx, qy, nx, ny = _foot_points(x, y, a, b)
    # Dense search: the nearest of 40,000 samples, then 401 about it (a long ellipse's samples
    # are up to 0.017 px apart).
    step = 2 * np.pi / 40_000
    phi = np.arange(40_000) * step
    best = np.concatenate([np.argmin(np.hypot(x[i:i + 250, None] - a * np.cos(phi),
                                              y[i:i + 250, None] - b * np.sin(phi)), axis=1)
                           for i in range(0, len(x), 250)])
    near = phi[best, None] + np.linspace(-step, step, 401)
    dense = np.min(np.hypot(x[:, None] - a * np.cos(near), y[:, None] - b * np.sin(near)), axis=1)
    assert np.allclose(np.hypot(x - qx, y - qy), dense, atol=1e-4)
    assert np.allclose((qx / a) ** 2 + (qy / b) ** 2, 1.0, atol=1e-6)
    inside = (x / a) ** 2 + (y / b) ** 2 < 1.0
    assert np.all((nx * (x - qx) + ny * (y - qy) < 0) == inside)  # signed: negative inside
    assert all(len(q) == 0 for q in _foot_points(np.zeros(0), np.zeros(0), a, b))


def _drawn_disc(center: tuple[float, float], semi_axes: tuple[float, float], angle_deg: float,
                size: int) -> np.ndarray:
    """A dark filled ellipse on gray, drawn by cv2 at sub-pixel precision (pixel i's centre at
    i: the convention of the ground truth and of every ellipse the fitter returns)."""
    image = np.full((size, size, 3), 170, np.uint8)
    f = 1 << 8
    cv2.ellipse(image, (round(center[0] * f), round(center[1] * f)),
                (round(semi_axes[0] * f), round(semi_axes[1] * f)), angle_deg, 0, 360,
                (40, 40, 40), -1, cv2.LINE_AA, 8)
    return image


@pytest.mark.parametrize('semi_major', [12.0, 110.0])  # crops upscaled ~4x, downscaled ~0.4x
def test_fitted_centres_are_unbiased_where_the_crop_is_resized(semi_major):
    """A resized crop's pixel centres map as (i + 0.5) s - 0.5, not i s: scaling indices put
    every centre (s - 1) / 2 working px (0.37 px at 4x) right of and below the wheel."""
    rng = np.random.default_rng(7)
    errors = []
    for _ in range(16):
        size = int(4 * semi_major)
        cx, cy = size / 2 + rng.uniform(-2, 2), size / 2 + rng.uniform(-2, 2)
        truth = Ellipse(cx, cy, semi_major, 0.6 * semi_major,
                        math.radians(90 + rng.uniform(-20, 20)))
        image = _drawn_disc((cx, cy), (semi_major, 0.6 * semi_major), math.degrees(truth.angle),
                            size)
        x0, y0, x1, y1 = (cx - semi_major, cy - semi_major, cx + semi_major, cy + semi_major)
        fitted = fit_wheel_ellipse(image, (x0, y0, x1, y1))
        assert fitted is not None
        errors.append((fitted.ellipse.center_x - cx, fitted.ellipse.center_y - cy))
    median = np.median(np.array(errors), axis=0)
    assert np.all(np.abs(median) < 0.1), median


def test_the_wheel_drawer_puts_its_wheels_where_its_truth_says():
    """render_wheel draws on a supersampled canvas: its truth is where the fitter finds it."""
    rng = np.random.default_rng(11)
    errors = []
    for _ in range(40):
        w = render_wheel(rng, size=int(rng.uniform(30, 120)), blur_px=0.0, occluder=False,
                         axis_ratio=float(rng.uniform(0.5, 1.0)))
        fitted = fit_wheel_ellipse(w.image, w.box)
        if fitted is not None:
            errors.append((fitted.ellipse.center_x - w.ellipse.center_x,
                           fitted.ellipse.center_y - w.ellipse.center_y))
    assert len(errors) >= 30
    median = np.median(np.array(errors), axis=0)
    assert np.all(np.abs(median) < 0.1), median
