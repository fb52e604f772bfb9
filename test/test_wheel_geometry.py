"""Wheel ellipse -> ground point and heading cue, checked against CameraModel.project_tyre (the
tyre outline: a torus of the tread's width)."""
from dataclasses import replace
import math

import numpy as np
import pytest
from scipy.optimize import linear_sum_assignment

from cyclist_state_ros.core.camera import tdcb_default_camera
from cyclist_state_ros.core.cyclist_association import (PairingParams, associate,
                                                        circular_mean, pair_wheels, TrackLife,
                                                        TrackLifeParams)
from cyclist_state_ros.core.types import Ellipse, WHEEL_FRONT, WHEEL_REAR, WHEEL_UNKNOWN
from cyclist_state_ros.core.wheel_geometry import (WheelGeometryParams, lean_from_tilt,
                                                   mid_plane_axis_ratio, wheels_on_ground,
                                                   wrap_angle)

CAM = tdcb_default_camera(1024, 512)
TREAD = 0.045  # m: the tyres' width (the outline: a torus of that cross-section, as drawn)
# Exact priors (one diameter, one tread width) so the estimates have no prior error either.
EXACT = WheelGeometryParams(wheel_diameter_min=0.7, wheel_diameter_max=0.7, tyre_width=TREAD,
                            tyre_width_sigma=0.0)


def wheel(x, y, heading, radius=0.35, camera=CAM, tread=TREAD):
    return camera.project_tyre(np.array([x, y, radius]),
                               np.array([-math.sin(heading), math.cos(heading), 0.0]), radius,
                               tread)


POSES = [(8.0, 0.0, 0.3), (15.0, 3.0, 1.57), (25.0, -5.0, 0.0), (6.0, -3.0, 2.5),
         (40.0, 2.0, 1.0), (10.0, 4.0, -1.2), (12.0, -2.0, 0.8)]


@pytest.mark.parametrize('x, y, heading', POSES)
def test_both_estimates_find_the_wheel(x, y, heading):
    w = wheels_on_ground([wheel(x, y, heading)], CAM, EXACT)
    assert w.valid[0]
    rng = math.hypot(x - CAM.x, y - CAM.y)
    # Contact: the lowest image point is the tangent point, a few cm from the true contact.
    assert np.linalg.norm(w.contact_xy[0] - (x, y)) < 0.05 + 0.002 * rng
    # Size: first-order exact in radius / range.
    assert np.linalg.norm(w.size_xy[0] - (x, y)) < 0.03 + 0.002 * rng
    assert np.linalg.norm(w.xy[0] - (x, y)) < 0.05 + 0.002 * rng


@pytest.mark.parametrize('x, y, heading', POSES)
def test_heading_is_one_of_the_axis_ratio_candidates(x, y, heading):
    w = wheels_on_ground([wheel(x, y, heading)], CAM, EXACT)
    error = np.min(np.abs(wrap_angle(w.heading_candidates(0) - heading)))
    assert math.degrees(error) < max(2.0, 3 * math.degrees(w.delta_sigma[0]))


@pytest.mark.parametrize('x, y, heading', [(20.0, 1.0, 0.05), (30.0, -2.0, 3.1),
                                             (12.0, 0.5, 0.12), (25.0, 3.0, -0.1)])
def test_the_tread_is_taken_out_of_an_edge_on_wheels_axis_ratio(x, y, heading):
    """An edge-on tyre's outline is a band the tread wide: read as a flat circle, its axis ratio
    turns the wheel several degrees away from the line of sight; with the tread it does not."""
    e = wheel(x, y, heading)
    # Without pixel noise, so the axis-ratio interval is the point itself.
    exact = replace(EXACT, ellipse_noise_px=0.01)
    flat = replace(exact, tyre_width=0.0)
    errors = {}
    for name, params in (('tread', exact), ('flat', flat)):
        w = wheels_on_ground([e], CAM, params)
        errors[name] = math.degrees(np.min(np.abs(wrap_angle(w.heading_candidates(0)
                                                             - heading))))
    assert errors['tread'] < 0.3
    assert errors['flat'] > 2.0
    # The outline is fatter than the tyre circle's own ellipse: read without the tread prior it
    # turns the wheel farther from edge-on.
    e_flat = wheel(x, y, heading, tread=0.0)
    assert wheels_on_ground([e_flat], CAM, flat).delta[0] < wheels_on_ground([e], CAM, flat).delta[0]


def test_tread_prior_spread_widens_the_axis_ratio_std():
    for q in (0.1, 0.5):
        _, tight = mid_plane_axis_ratio(q, 0.01, EXACT)
        _, loose = mid_plane_axis_ratio(q, 0.01, replace(EXACT, tyre_width_sigma=0.015))
        assert loose > tight
        assert mid_plane_axis_ratio(q, 0.01, replace(EXACT, tyre_width=0.0)) == (q, 0.01)


def test_covariance_is_honest_under_pixel_noise():
    """Monte Carlo: the fused ground point's error is within its claimed covariance (NEES about
    1, where an exact one would give 2: the size prior's error is inflated on purpose)."""
    rng = np.random.default_rng(1)
    params = WheelGeometryParams(ellipse_noise_px=1.0, pitch_sigma=0.0)
    truth = np.array([18.0, -2.0])
    e = wheel(*truth, 1.2, radius=0.31)  # the prior's mean radius: no prior bias
    nees = []
    for _ in range(300):
        n = rng.normal(0.0, 1.0, 5)
        noisy = Ellipse(e.center_x + n[0], e.center_y + n[1], e.semi_major + n[2],
                        e.semi_minor + n[3], e.angle + n[4] / e.semi_major)
        w = wheels_on_ground([noisy], CAM, params)
        d = w.xy[0] - truth
        nees.append(d @ np.linalg.solve(w.cov[0], d))
    # About 1: the size estimate's prior error is inflated by size_error_frames on purpose.
    assert 0.8 < np.mean(nees) < 3.5


def test_range_uncertainty_grows_with_distance():
    near = wheels_on_ground([wheel(8.0, 0.0, 1.5)], CAM)
    far = wheels_on_ground([wheel(30.0, 0.0, 1.5)], CAM)
    assert far.cov[0, 0, 0] > 4 * near.cov[0, 0, 0]


@pytest.mark.parametrize('bad, reason', [
    (Ellipse(float('nan'), 200.0, 10.0, 5.0, 0.0), 'non-finite'),
    (Ellipse(500.0, 300.0, 1.0, 0.5, 0.0), 'degenerate'),
    (Ellipse(500.0, 100.0, 10.0, 8.0, 0.0), 'horizon'),
])
def test_bad_ellipses_are_rejected_with_a_reason(bad, reason):
    w = wheels_on_ground([bad, wheel(10.0, 0.0, 1.0)], CAM)
    assert not w.valid[0] and reason in w.reason[0]
    assert w.valid[1] and w.reason[1] == ''


def test_empty_input():
    w = wheels_on_ground([], CAM)
    assert len(w) == 0 and pair_wheels(w) == []


def bike(x, y, heading, wheelbase=1.05, labels=True):
    u = np.array([math.cos(heading), math.sin(heading)])
    front, rear = np.array([x, y]) + 0.5 * wheelbase * u, np.array([x, y]) - 0.5 * wheelbase * u
    ell = [wheel(*front, heading), wheel(*rear, heading)]
    lab = [WHEEL_FRONT, WHEEL_REAR] if labels else [WHEEL_UNKNOWN, WHEEL_UNKNOWN]
    return ell, lab


def test_pairing_two_cyclists_without_groups():
    e1, l1 = bike(12.0, -3.0, 1.4)
    e2, l2 = bike(14.0, 2.5, 0.2)
    ellipses, labels = e1 + e2, l1 + l2
    order = [2, 0, 3, 1]  # shuffled
    w = wheels_on_ground([ellipses[i] for i in order], CAM, EXACT)
    cyclists = pair_wheels(w, np.array([labels[i] for i in order]))
    assert len(cyclists) == 2
    centres = sorted(tuple(np.round(c.xy, 1)) for c in cyclists)
    assert np.allclose(centres, [(12.0, -3.0), (14.0, 2.5)], atol=0.15)
    for c in cyclists:
        assert c.n_wheels == 2 and not c.heading_mod_pi
        expected = 1.4 if c.xy[1] < 0 else 0.2
        assert abs(wrap_angle(c.heading - expected)) < 0.25


def test_unlabelled_pair_heading_is_known_modulo_pi():
    e, _ = bike(10.0, -2.0, 1.5, labels=False)
    w = wheels_on_ground(e, CAM, EXACT)
    (c,) = pair_wheels(w, np.array([WHEEL_UNKNOWN, WHEEL_UNKNOWN]))
    assert c.heading_mod_pi
    diff = wrap_angle(2 * (c.heading - 1.5)) / 2
    assert abs(diff) < 0.2


def test_detector_groups_win_and_single_wheels_stay_single():
    e1, l1 = bike(12.0, -3.0, 1.4)
    lone = wheel(20.0, 4.0, 0.0)
    w = wheels_on_ground(e1 + [lone], CAM, EXACT)
    cyclists = pair_wheels(w, np.array(l1 + [WHEEL_FRONT]), np.array([7, 7, -1]))
    assert sorted(c.n_wheels for c in cyclists) == [1, 2]
    single = next(c for c in cyclists if c.n_wheels == 1)
    assert single.single_wheel_label == WHEEL_FRONT
    # A lone wheel's centre is half a wheelbase away in an unknown direction: wider covariance.
    assert single.cov[0, 0] > single.single_wheel_cov[0, 0]


def test_two_front_wheels_never_pair():
    a = wheel(12.0, -3.0, 1.4)
    b = wheel(12.0, -2.0, 1.4)
    w = wheels_on_ground([a, b], CAM, EXACT)
    assert len(pair_wheels(w, np.array([WHEEL_FRONT, WHEEL_FRONT]))) == 2


def test_associate_respects_the_gate():
    cost = np.array([[1.0, 50.0], [np.inf, 2.0], [3.0, np.inf]])
    matches, rows, cols = associate(cost, gate=10.0)
    assert sorted(matches) == [(0, 0), (1, 1)] and rows == [2] and cols == []


@pytest.mark.parametrize('shape', [(1, 1), (1, 4), (5, 1)])
def test_associate_with_one_track_or_measurement_is_the_hungarian_optimum(shape):
    # The single-row and single-column case skips the solver: it must answer as the solver
    # does, barred cells (inf, NaN, over the gate) included.
    rng = np.random.default_rng(7)
    for _ in range(200):
        cost = rng.uniform(0.0, 20.0, shape)
        cost[rng.random(shape) < 0.3] = np.inf
        cost[rng.random(shape) < 0.1] = np.nan
        matches, rows, cols = associate(cost, gate=12.0)
        allowed = np.isfinite(cost) & (cost <= 12.0)
        r, c = linear_sum_assignment(np.where(allowed, cost, 1e9))
        expected = [(int(i), int(j)) for i, j in zip(r, c) if allowed[i, j]]
        assert matches == expected
        assert rows == [i for i in range(shape[0]) if i not in {m[0] for m in matches}]
        assert cols == [j for j in range(shape[1]) if j not in {m[1] for m in matches}]


def test_circular_mean_weighs_by_inverse_variance_across_the_wrap():
    # Plain floats: the numpy formula's numbers, to round-off.
    rng = np.random.default_rng(3)
    for _ in range(500):
        n = int(rng.integers(1, 4))
        angles = rng.uniform(-4.0, 4.0, n)
        sigmas = rng.uniform(5e-4, 1.0, n)
        w = 1.0 / np.maximum(sigmas, 1e-3) ** 2
        ref = angles[np.argmax(w)]
        mean = ref + np.sum(w * wrap_angle(angles - ref)) / np.sum(w)
        heading, sigma = circular_mean(list(angles), list(sigmas))
        assert heading == pytest.approx(float(wrap_angle(mean)), abs=1e-12)
        assert sigma == pytest.approx(1.0 / math.sqrt(np.sum(w)), rel=1e-12)
    heading, sigma = circular_mean([math.pi - 0.1, -math.pi + 0.1], [0.1, 0.1])
    assert heading == pytest.approx(math.pi) and sigma == pytest.approx(0.1 / math.sqrt(2))


def test_track_life_m_of_n():
    life = TrackLife(TrackLifeParams(confirm_hits=3, confirm_window=5, delete_misses_confirmed=3))
    for hit, t in [(True, 0.0), (False, 0.1), (True, 0.2)]:
        life.record(hit, t)
    assert life.status == 'tentative'
    life.record(True, 0.3)
    assert life.status == 'confirmed'
    for t in (0.4, 0.5):
        life.record(False, t)
        assert not life.dead(t)
    life.record(False, 0.6)
    assert life.dead(0.6)


def test_pairing_params_validate():
    with pytest.raises(ValueError, match='wheelbase'):
        PairingParams(wheelbase_min=1.5, wheelbase_max=1.0)
    with pytest.raises(ValueError, match='diameter'):
        WheelGeometryParams(wheel_diameter_min=0.8, wheel_diameter_max=0.6)


def leaned_wheel(x, y, heading, lean, radius=0.35, camera=CAM):
    """A wheel leaning by `lean` (+ to its left) about its ground contact, as in a turn."""
    from collision_sim import wheel_ellipse
    return wheel_ellipse(camera, np.array([x, y]), heading, radius, lean)


@pytest.mark.parametrize('x, y, heading', [(12.0, -2.0, 0.1), (25.0, 3.0, math.pi - 0.2),
                                           (40.0, -3.5, 0.0), (8.0, 1.5, 3.0)])
@pytest.mark.parametrize('lean', [-0.3, -0.1, 0.0, 0.15])
def test_lean_is_read_from_the_tilt_of_a_wheel_seen_end_on(x, y, heading, lean):
    w = wheels_on_ground([leaned_wheel(x, y, heading, lean)], CAM, EXACT)
    est, sigma = lean_from_tilt(w.tilt, w.tilt_sigma, w.lean_basis, heading)
    assert est[0] == pytest.approx(lean, abs=0.01)
    assert sigma[0] < 0.15  # about 1 px over the semi-major (9 px at 40 m)
    # The heading is known only to the track's accuracy: a few degrees move the lean little.
    est_off, _ = lean_from_tilt(w.tilt, w.tilt_sigma, w.lean_basis, heading + 0.05)
    assert est_off[0] == pytest.approx(lean, abs=0.03)
    # Read against the reversed heading (a track whose motion points the wrong way) the same
    # tilt is the opposite lean: the heading must be the direction of motion, not its axis.
    est_rev, _ = lean_from_tilt(w.tilt, w.tilt_sigma, w.lean_basis, heading + math.pi)
    assert est_rev[0] == pytest.approx(-lean, abs=0.01)


def test_lean_of_a_wheel_seen_from_the_side_is_unknown():
    """Seen from the side a leaning wheel only shortens: its tilt says (almost) nothing."""
    side = wheels_on_ground([leaned_wheel(15.0, 0.0, math.pi / 2, 0.2)], CAM, EXACT)
    end_on = wheels_on_ground([leaned_wheel(15.0, 0.0, 0.05, 0.2)], CAM, EXACT)
    _, side_sigma = lean_from_tilt(side.tilt, side.tilt_sigma, side.lean_basis, math.pi / 2)
    _, end_sigma = lean_from_tilt(end_on.tilt, end_on.tilt_sigma, end_on.lean_basis, 0.05)
    assert side_sigma[0] > 10 * end_sigma[0]


def test_tyre_outline_is_a_torus_of_the_treads_width():
    c, r = np.array([20.0, 1.0, 0.35]), 0.35
    end_on, side = np.array([0.0, 1.0, 0.0]), np.array([1.0, 0.0, 0.0])  # heading 0, pi/2
    assert CAM.project_tyre(c, end_on, r, 0.0) == CAM.project_circle(c, end_on, r)
    mid, outline = CAM.project_circle(c, end_on, r), CAM.project_tyre(c, end_on, r, TREAD)
    # Seen (nearly) end-on the outline is a band the tread's image width wide, as tall.
    depth = math.hypot(c[0] - CAM.x, c[1] - CAM.y)
    assert outline.semi_minor - mid.semi_minor == pytest.approx(
        0.5 * CAM.fx * TREAD / depth, rel=0.05)
    assert outline.semi_major == pytest.approx(mid.semi_major, abs=0.05)
    # From the side the tread hides behind the wheel: the outline is the circle's ellipse.
    mid, outline = CAM.project_circle(c, side, r), CAM.project_tyre(c, side, r, TREAD)
    assert outline.semi_major == pytest.approx(mid.semi_major, rel=0.005)
    assert outline.semi_minor == pytest.approx(mid.semi_minor, rel=0.005)


def test_a_tread_as_wide_as_the_tyre_is_refused():
    """No tube circle is left (radius - tread / 2 <= 0): an error, not a singular homography."""
    c, n = np.array([20.0, 1.0, 0.35]), np.array([1.0, 0.0, 0.0])
    for tread in (0.7, 0.9):
        with pytest.raises(ValueError):
            CAM.project_tyre(c, n, 0.35, tread)
    assert CAM.project_tyre(c, n, 0.35, 0.69) is not None


def test_a_tyre_width_not_below_the_wheel_diameter_is_refused():
    """k = tyre_width / (2 r) >= 1 would flip the tread correction's sign."""
    with pytest.raises(ValueError):
        WheelGeometryParams(wheel_diameter_min=0.2, wheel_diameter_max=0.3, tyre_width=0.2)
    WheelGeometryParams(wheel_diameter_min=0.3, wheel_diameter_max=1.0, tyre_width=0.15)


def test_wrap_angle_maps_scalars_and_arrays_to_half_open_pi_interval():
    angles = np.array([-7.0, -math.pi, -1.0, 0.0, math.pi, 3.5, 12.0])
    wrapped = wrap_angle(angles)
    assert np.all(wrapped > -math.pi - 1e-12) and np.all(wrapped <= math.pi)
    assert np.allclose(np.sin(wrapped), np.sin(angles)) and np.allclose(np.cos(wrapped),
                                                                        np.cos(angles))
    assert wrap_angle(-math.pi) == pytest.approx(math.pi)
    for a in angles:
        assert wrap_angle(float(a)) == pytest.approx(float(wrap_angle(np.array(a))), abs=1e-12)
    # Long arrays (a particle cloud's) take another formula: the same angles, the same interval.
    many = np.random.default_rng(0).uniform(-20.0, 20.0, 5000)
    many[:len(angles)] = angles
    long_wrapped = wrap_angle(many)
    assert np.all(long_wrapped > -math.pi) and np.all(long_wrapped <= math.pi)
    short_wrapped = np.concatenate([wrap_angle(c) for c in np.array_split(many, 50)])
    assert np.allclose(long_wrapped, short_wrapped, rtol=0.0, atol=1e-12)


def test_camera_mounting_is_cached_read_only_and_per_camera():
    """The rotation and position are cached on the frozen camera: nobody may change them in
    place, and a camera made from another by replace() computes its own."""
    cam = tdcb_default_camera()
    with pytest.raises(ValueError):
        cam.position[0] = 0.0
    with pytest.raises(ValueError):
        cam.rotation_base_from_optical[0, 0] = 2.0
    cached = cam.rotation_base_from_optical
    turned = replace(cam, yaw=cam.yaw + 0.3, x=cam.x + 1.0)
    c, s = math.cos(0.3), math.sin(0.3)
    rz = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    np.testing.assert_allclose(turned.rotation_base_from_optical, rz @ cached, atol=1e-12)
    np.testing.assert_allclose(turned.position, cam.position + [1.0, 0.0, 0.0])
    assert cam.rotation_base_from_optical is cached


def test_a_box_ellipse_is_trusted_less_and_says_nothing_of_the_lean():
    e = wheel(15.0, 3.0, 1.4)
    both = wheels_on_ground([e, e], CAM, EXACT, from_box=np.array([False, True]))
    assert both.valid.all()
    fitted, boxed = np.trace(both.cov[0]), np.trace(both.cov[1])
    assert boxed > 4.0 * fitted  # 0.1 semi-majors (3 px here) against 1 px of noise
    assert np.isfinite(both.tilt_sigma[0]) and np.isnan(both.tilt_sigma[1])
    assert both.ratio_sigma[1] > both.ratio_sigma[0]
    alone = wheels_on_ground([e], CAM, EXACT)
    assert np.allclose(alone.cov[0], both.cov[0]) and np.allclose(alone.xy[0], both.xy[0])
    with pytest.raises(ValueError, match='from_box has 1 entries for 2 ellipses'):
        wheels_on_ground([e, e], CAM, EXACT, from_box=np.array([True]))


def test_a_fit_backed_by_less_of_its_outline_is_placed_less_surely():
    e = wheel(15.0, 3.0, 1.4)
    params = WheelGeometryParams(ellipse_noise_px=1.0, support_noise_px=2.0)
    w = wheels_on_ground([e] * 4, CAM, params, support=np.array([1.0, 0.6, 0.3, 0.1]))
    assert w.valid.all()
    spread = [np.trace(c) for c in w.cov]
    # Down to 1 - 1 / 2 = 0.5 support the floor holds; below, the pixel std is 2 (1 - s).
    assert spread[1] == pytest.approx(spread[0])
    assert spread[0] < spread[2] < spread[3]
    # The same ellipse, about the same point (the contact and size estimates' weights move).
    assert np.allclose(w.xy, w.xy[0], atol=0.05)
    # Its shape is measured as well as before: the lean and the axis ratio keep their noise.
    assert np.allclose(w.tilt_sigma, w.tilt_sigma[0])
    assert np.allclose(w.ratio_sigma, w.ratio_sigma[0])
    # No support (ground truth) is full support; 0 turns the growth off.
    alone = wheels_on_ground([e], CAM, params)
    assert np.allclose(alone.cov[0], w.cov[0])
    flat = wheels_on_ground([e], CAM, replace(params, support_noise_px=0.0),
                            support=np.array([0.3]))
    assert np.allclose(flat.cov[0], w.cov[0])
    # A box's inscribed ellipse keeps its own noise whatever support it carries (0).
    boxed = wheels_on_ground([e, e], CAM, params, from_box=np.array([True, True]),
                             support=np.array([0.0, 1.0]))
    assert np.allclose(boxed.cov[0], boxed.cov[1])
    with pytest.raises(ValueError, match='support has 1 entries for 2 ellipses'):
        wheels_on_ground([e, e], CAM, params, support=np.array([1.0]))
    with pytest.raises(ValueError, match='support_noise_px'):
        WheelGeometryParams(support_noise_px=-1.0)
