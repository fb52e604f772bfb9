"""Path prediction, TTC, probability and warning hysteresis; the parameter file; the evaluation."""
import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import pytest

from collision_sim import crossing_clear, crossing_collision
from cyclist_state_ros.core.collision import (_prediction, CollisionParams, CollisionPredictor,
                                              WarningHysteresis, ego_poses, first_inside,
                                              predict_paths, raw_level)
from cyclist_state_ros.core.ego import EgoVehicle
from cyclist_state_ros.core.predictor_params import (DEFAULT_PARAM_FILE, PARAMETERS,
                                                     load_predictor_params)
from cyclist_state_ros.core.tracking import CyclistTracker, MotionSamples
from cyclist_state_ros.core.types import LEVEL_CAUTION, LEVEL_CRITICAL, LEVEL_NONE, LEVEL_WARNING


def test_ttc_of_a_crossing_point_is_exact():
    ego = EgoVehicle()
    times = CollisionParams().times
    # Standing ego; a point 2 m right of the car's nose moving left at 2 m/s: enters |y| <= 0.9
    # at t = (2 - 0.9) / 2 = 0.55 s.
    motion = MotionSamples(np.array([[ego.x_front - 0.5, -2.0]]), np.array([math.pi / 2]),
                           np.array([2.0]), np.zeros(1))
    paths = predict_paths(motion, times)
    t = first_inside(paths, ego_poses(0.0, 0.0, times), times, ego, 0.0)
    assert t[0] == pytest.approx(0.6, abs=1e-9)  # first sample at or after 0.55 s
    # The ego at 10 m/s: by 0.55 s its rear bumper is 4.5 m ahead of the point, which misses.
    t_moving = first_inside(paths, ego_poses(10.0, 0.0, times), times, ego, 0.0)
    assert math.isinf(t_moving[0])


def test_braking_hypotheses_stop_instead_of_reversing():
    motion = MotionSamples(np.zeros((1, 2)), np.zeros(1), np.array([2.0]), np.zeros(1))
    path = predict_paths(motion, np.array([0.0, 1.0, 2.0, 3.0]), accel=np.array([-2.0]))
    assert path[0, :, 0] == pytest.approx([0.0, 1.0, 1.0, 1.0])


@pytest.mark.parametrize('n_colliding', [0, 1, 2, 7, 8])
def test_probability_and_ttc_of_the_hypotheses(n_colliding):
    # Row 0 is the mean path, which never collides here: the TTC is the colliding hypotheses'
    # median (np.median's value, even counts averaging the middle two), the probability their
    # share.
    ego = EgoVehicle()
    rng = np.random.default_rng(n_colliding)
    ttc = np.full(21, np.inf)
    ttc[1 + rng.choice(20, n_colliding, replace=False)] = rng.uniform(0.1, 3.0, n_colliding)
    paths = np.zeros((21, 31, 2))
    paths[0, 0] = (ego.x_front + 3.0, 4.0)
    pred = _prediction(paths, ttc, ego)
    assert pred.probability == n_colliding / 20
    hits = ttc[1:][np.isfinite(ttc[1:])]
    assert pred.time_to_collision == (float(np.median(hits)) if n_colliding else math.inf)
    assert pred.distance == pytest.approx(math.hypot(3.0, 4.0 - ego.width / 2))
    ttc[0] = 1.25  # a colliding mean path gives the TTC
    assert _prediction(paths, ttc, ego).time_to_collision == 1.25


def test_hysteresis_raises_after_frames_and_holds():
    params = CollisionParams(raise_frames=2, hold_s=0.5, p_hysteresis=0.1, ttc_hysteresis_s=0.3)
    h = WarningHysteresis(params)
    seq = [(0.0, 0.9, 2.0), (0.1, 0.9, 2.0), (0.2, 0.35, 2.0), (0.3, 0.1, math.inf),
           (0.4, 0.1, math.inf), (0.5, 0.1, math.inf), (0.6, 0.1, math.inf), (0.9, 0.1, math.inf)]
    levels = [h.update('a', t, p, ttc) for t, p, ttc in seq]
    # Raised at the second frame; 0.35 is within the 0.1 slack of p_warning 0.4: kept; then
    # no support from 0.3 s: held for 0.5 s, dropped at 0.8 s or later.
    assert levels[:3] == [LEVEL_NONE, LEVEL_WARNING, LEVEL_WARNING]
    assert levels[3:6] == [LEVEL_WARNING] * 3
    assert levels[-1] == LEVEL_NONE


def test_each_level_counts_its_own_run_of_frames():
    """A CAUTION frame before two WARNING frames shows CAUTION, then WARNING at the second of
    them (not two frames later); a WARNING frame between CAUTIONs shows only CAUTION."""
    params = CollisionParams(raise_frames=2, p_caution=0.15, ttc_caution_s=3.0, p_warning=0.55,
                             ttc_warning_s=2.6, p_critical=0.95, ttc_critical_s=0.5)
    ramp = [(0.3, 2.8), (0.8, 2.4), (0.8, 2.3), (0.8, 2.2)]  # raw C, W, W, W
    h = WarningHysteresis(params)
    assert [h.update('a', 0.1 * k, p, ttc) for k, (p, ttc) in enumerate(ramp)] == \
        [LEVEL_NONE, LEVEL_CAUTION, LEVEL_WARNING, LEVEL_WARNING]
    h = WarningHysteresis(params)
    flicker = [(0.3, 2.8), (0.8, 2.4), (0.3, 2.8), (0.3, 2.8)]  # raw C, W, C, C
    assert max(h.update('a', 0.1 * k, p, ttc) for k, (p, ttc) in enumerate(flicker)) == \
        LEVEL_CAUTION


def test_a_level_holds_while_an_alternative_prediction_supports_it():
    """A lean turn's braked and unbraked predictions both judge the level: a CRITICAL stays
    while either supports it (here the kept one only supports WARNING, the other CRITICAL)."""
    params = CollisionParams(raise_frames=1, hold_s=0.5)
    kept, other = (0.9, 2.0), (0.6, 1.4)  # raw WARNING both; relaxed WARNING and CRITICAL

    def levels(alternatives):
        h = WarningHysteresis(params)
        out = [h.update('c', 0.0, 0.9, 1.0)]
        out += [h.update('c', 0.1 * k, *kept, alternatives=alternatives) for k in range(1, 12)]
        return out
    assert levels(())[0] == LEVEL_CRITICAL and levels(())[-1] == LEVEL_WARNING
    assert levels((other,)) == [LEVEL_CRITICAL] * 12


def test_single_frame_spike_never_shows():
    h = WarningHysteresis(CollisionParams(raise_frames=2))
    levels = [h.update('a', 0.1 * k, p, 0.5) for k, p in enumerate([0.0, 0.99, 0.0, 0.0])]
    assert max(levels) == LEVEL_NONE


def run_scene(scene, filter_name='kalman', **collision_overrides):
    import dataclasses
    params = load_predictor_params()
    tracker_params, collision_params = params.with_filter(filter_name)
    collision_params = dataclasses.replace(collision_params, **collision_overrides)
    tracker = CyclistTracker(tracker_params)
    predictor = CollisionPredictor(scene.ego, collision_params)
    levels = []
    for f in scene.frames:
        step = tracker.step(f.time, f.frame, scene.camera, scene.ego_speed, scene.ego_yaw_rate)
        warnings = predictor.warnings(f.time, step.tracks, scene.ego_speed, scene.ego_yaw_rate)
        levels.append((f.time, max((w.level for w in warnings), default=LEVEL_NONE), warnings))
    return levels


@pytest.mark.parametrize('filter_name', ['kalman', 'particle'])
def test_collision_course_warns_early_and_clear_course_does_not(filter_name):
    scene = crossing_collision(noise_px=1.0, seed=2)
    levels = run_scene(scene, filter_name)
    t_warn = next(t for t, lv, _ in levels if lv >= LEVEL_WARNING)
    assert scene.collision_time - t_warn >= 1.0
    assert any(lv == LEVEL_CRITICAL for _, lv, _ in levels)
    clear = run_scene(crossing_clear(noise_px=1.0, seed=2), filter_name)
    assert max(lv for _, lv, _ in clear) <= LEVEL_CAUTION


def test_warning_fields():
    levels = run_scene(crossing_collision(noise_px=1.0, seed=2))
    _, _, warnings = next(x for x in levels if x[1] >= LEVEL_WARNING)
    w = warnings[0]
    assert 0.0 <= w.probability <= 1.0 and 0.0 <= w.time_to_collision <= 3.0
    assert w.predicted_path.shape == (31, 2) and w.path_dt == pytest.approx(0.1)
    assert w.distance > 0


def test_param_file_lists_every_parameter_and_loads():
    text = DEFAULT_PARAM_FILE.read_text()
    for spec in PARAMETERS:
        assert f'{spec.field}:' in text, spec.name
    params = load_predictor_params()
    assert params.collision.horizon_s == pytest.approx(3.0)


def test_bad_param_files_name_the_problem(tmp_path):
    bad = tmp_path / 'p.yaml'
    bad.write_text('/**:\n  ros__parameters:\n    collision:\n      horizon_s: 99.0\n')
    with pytest.raises(ValueError, match='horizon_s = 99.0 outside'):
        load_predictor_params(bad)
    bad.write_text('/**:\n  ros__parameters:\n    collision:\n      horizon: 2.0\n')
    with pytest.raises(ValueError, match='collision.horizon'):
        load_predictor_params(bad)
    with pytest.raises(FileNotFoundError, match='not found'):
        load_predictor_params(tmp_path / 'missing.yaml')


def test_evaluate_collision_command_on_synthetic_scenes(tmp_path):
    pytest.importorskip('cyclist_state_ros.data.synth.scenarios')
    from cyclist_state_ros.cli import main
    out = tmp_path / 'eval.json'
    rc = main(['evaluate', 'collision', '--synth', '1', '--seed', '3', '--scenario',
               'crossing_collision', '--filter', 'both', '--json', str(out),
               '--plot', str(tmp_path / 'eval.png'), '--video', str(tmp_path / 'videos')])
    assert rc == 0
    import cv2
    assert cv2.imread(str(tmp_path / 'eval.png')) is not None
    # One top-view video per filter, every frame of the 60-frame scene, at its 10 Hz.
    videos = sorted(p.name for p in (tmp_path / 'videos').iterdir())
    assert videos == ['crossing_collision_3_kalman.mp4', 'crossing_collision_3_particle.mp4']
    capture = cv2.VideoCapture(str(tmp_path / 'videos' / videos[0]))
    assert capture.get(cv2.CAP_PROP_FPS) == pytest.approx(10.0)
    frames = []
    while True:
        ok, frame = capture.read()
        if not ok:
            break
        frames.append(frame)
    assert len(frames) == 60 and frames[0].shape == (700, 400, 3)
    # The scene ends in a collision: some frame is framed in red (CRITICAL), the first is not.
    def red_frame(f):
        return f[1, :, 2].mean() > 180 and f[1, :, 0].mean() < 80
    assert not red_frame(frames[0]) and any(red_frame(f) for f in frames)
    data = json.loads(out.read_text())
    for block in ('kalman', 'particle'):
        for key in ('recall', 'false_alarm_rate', 'lead_time_median_s', 'lead_time_min_s',
                    'position_error_1s_median_m', 'heading_error_median_deg', 'ms_per_update'):
            assert key in data[block]
        assert data[block]['sequences'] == 1 and data[block]['collision_cyclists'] == 1


def test_evaluate_collision_rejects_bad_arguments(tmp_path, capsys):
    from cyclist_state_ros.cli import main
    assert main(['evaluate', 'collision', '--bags', str(tmp_path / 'nope')]) == 2
    assert 'not found' in capsys.readouterr().err
    assert main(['evaluate', 'collision', '--synth', '2', '--pixel-noise', '-1']) == 2
    assert main(['evaluate', 'collision', '--synth', '1', '--plot', 'out.jpg']) == 2
    assert 'out.jpg' in capsys.readouterr().err
    (tmp_path / 'a_file').write_text('')
    assert main(['evaluate', 'collision', '--synth', '1', '--video',
                 str(tmp_path / 'a_file')]) == 2
    assert 'a_file: exists and is not a folder' in capsys.readouterr().err


def write_truth_bag(path: Path, truth, camera) -> None:
    """A bag with what tdcb2bag writes for ground truth (no images: the gt source needs none)."""
    from cyclist_state_ros import conversions
    from cyclist_state_ros.data.bag import BagWriter
    from cyclist_state_ros.data import tdcb_bag as tb
    with BagWriter(path) as bag:
        for f in truth.frames:
            stamp = tb.frame_stamp_ns(truth.sequence, f.frame, truth.fps)
            header = conversions.make_header(stamp, conversions.CAMERA_FRAME)
            base = conversions.base_header(header)
            bag.write(tb.CAMERA_INFO_TOPIC, conversions.camera_to_camera_info(camera, header),
                      stamp)
            bag.write(tb.ODOMETRY_TOPIC, conversions.ego_motion_to_odometry(
                header, f.ego.speed, f.ego.yaw_rate, f.ego.x, f.ego.y, f.ego.yaw), stamp)
            _, ellipses = tb.truth_wheels(f, 1.0)
            bag.write(tb.GT_ELLIPSES_TOPIC, conversions.ellipses_to_msg(header, ellipses), stamp)
            bag.write(tb.GT_STATES_TOPIC, conversions.states_to_msg(base, tb.truth_states(f)),
                      stamp)
            bag.write(tb.GT_COLLISIONS_TOPIC, conversions.warnings_to_msg(
                base, tb.truth_collisions(truth, f)), stamp)


def test_evaluate_collision_on_bags(tmp_path):
    pytest.importorskip('cyclist_state_ros.data.synth.scenarios')
    from cyclist_state_ros.cli import main
    from cyclist_state_ros.core.camera import tdcb_default_camera
    from cyclist_state_ros.data.collision_eval_data import scene_truth
    from cyclist_state_ros.data.synth.scenarios import sample_scene
    camera = tdcb_default_camera(1024, 512)
    for scenario in ('crossing_collision', 'crossing_clear'):
        truth = scene_truth(sample_scene(scenario, 3, 50, 10.0, camera), camera)
        write_truth_bag(tmp_path / 'bags' / scenario, truth, camera)
    out = tmp_path / 'eval.json'
    assert main(['evaluate', 'collision', '--bags', str(tmp_path / 'bags'), '--source', 'gt',
                 '--filter', 'kalman', '--json', str(out)]) == 0
    data = json.loads(out.read_text())
    assert data['sequences'] == 2 and data['collision_cyclists'] == 1
    assert data['recall'] == 1.0 and data['lead_time_min_s'] >= 1.0
    assert data['false_alarm_rate'] == 0.0
    assert data['position_error_0s_median_m'] < 0.5


def test_evaluate_collision_with_the_renderers_own_truth(tmp_path):
    pytest.importorskip('cyclist_state_ros.data.synth.render')
    from cyclist_state_ros.cli import main
    out = tmp_path / 'eval.json'
    assert main(['evaluate', 'collision', '--synth', '1', '--seed', '1', '--scenario',
                 'crossing_clear', '--frames', '30', '--width', '640', '--height', '320',
                 '--render-truth', '--filter', 'kalman', '--json', str(out)]) == 0
    data = json.loads(out.read_text())
    assert data['run']['render_truth'] is True and data['sequences'] == 1
    assert data['false_alarm_rate'] == 0.0


def test_a_capped_track_shows_at_most_caution():
    h = WarningHysteresis(CollisionParams(raise_frames=1))
    assert h.update('young', 0.0, 1.0, 0.5, max_level=LEVEL_CAUTION) == LEVEL_CAUTION
    assert h.update('young', 0.1, 1.0, 0.5) == LEVEL_CRITICAL  # cap lifted: raised at once


def test_scene_truth_wheels_are_the_renderers_leaned_wheels():
    """The evaluation's wheel truth (no rendering) equals the renderer's own truth ellipses,
    including a turning, leaning cyclist (upright wheels would differ by degrees)."""
    pytest.importorskip('cyclist_state_ros.data.synth.render')
    from cyclist_state_ros.core.camera import tdcb_default_camera
    from cyclist_state_ros.data.collision_eval_data import rendered_scene_truth, scene_truth
    from cyclist_state_ros.data.synth.scenarios import sample_scene
    camera = tdcb_default_camera(640, 320)
    scene = sample_scene('turn_across', 2, 30, 10.0, camera)
    ours = scene_truth(scene, camera)
    theirs = rendered_scene_truth(scene, camera, 2)
    compared = 0
    for fo, ft in zip(ours.frames, theirs.frames):
        by_key = {(w.trackid, w.wheel): w.ellipse for w in ft.wheels}
        for w in fo.wheels:
            e = by_key.get((w.trackid, w.wheel))
            if e is None:
                continue  # fully occluded in the render
            compared += 1
            assert abs(w.ellipse.center_x - e.center_x) < 1e-6
            assert abs(w.ellipse.center_y - e.center_y) < 1e-6
            assert abs(w.ellipse.semi_major - e.semi_major) < 1e-6
            assert abs(w.ellipse.semi_minor - e.semi_minor) < 1e-6
    assert compared > 20


def test_turn_across_turns_early_enough_to_warn():
    """turn_across scenes: the turn starts >= 2 s before contact, at 3-4.5 m/s on a radius a
    cyclist rides (lateral acceleration <= 3 m/s^2)."""
    from cyclist_state_ros.core.camera import tdcb_default_camera
    from cyclist_state_ros.data.synth.scenarios import TURN_LEAD_MIN, sample_scene
    camera = tdcb_default_camera(1024, 512)
    for seed in range(8):
        spec = sample_scene('turn_across', seed, 60, 10.0, camera).cyclists[0]
        t = np.linspace(0.0, spec.collision_time, 400)
        st = spec.motion.state(t)
        assert np.all((st['speed'] >= 3.0) & (st['speed'] <= 4.5))
        turn_rate = np.abs(np.diff(np.unwrap(st['heading'])) / np.diff(t))
        assert np.max(st['speed'][1:] * turn_rate) <= 3.0 + 0.3  # v * omega = v^2 / R
        assert turn_rate.max() > 0.2  # it does turn before contact
        t_turn = float(t[1:][np.argmax(turn_rate > 0.05)])
        assert spec.collision_time - t_turn >= TURN_LEAD_MIN - 0.15, seed


def test_kerb_stop_brakes_smoothly_to_a_stop_before_the_kerb():
    """kerb_stop scenes: a deliberate, smooth stop (0.8-2 m/s^2 from the first frames), the
    front wheel 0.5-1 m before the kerb; not a full-speed ride with a late brake."""
    from cyclist_state_ros.core.camera import tdcb_default_camera
    from cyclist_state_ros.data.synth.geometry import world_to_road
    from cyclist_state_ros.data.synth.scenarios import sample_scene
    camera = tdcb_default_camera(1024, 512)
    for seed in range(8):
        scene = sample_scene('kerb_stop', seed, 60, 10.0, camera)
        spec = scene.cyclists[0]
        t = np.linspace(0.0, scene.duration, 600)
        speed = spec.motion.state(t)['speed']
        decel = -np.diff(speed) / np.diff(t)
        braking = decel > 1e-6
        assert 0.8 - 1e-6 <= decel[braking].max() <= 2.0 + 1e-6
        stopped = t[1:][np.argmax(speed[1:] == 0.0)]
        brake_start = t[np.argmax(braking)]
        assert brake_start <= 0.2, seed  # already braking as it comes into view
        assert speed[-1] == 0.0 and 2.0 - 0.05 <= stopped - brake_start <= 4.0 + 0.05, seed
        _, front = spec.motion.contacts(np.array([scene.duration]))
        _, d = world_to_road(front[:, 0], front[:, 1], scene.road.curvature)
        kerb_gap = min(abs(d[0] - scene.road.right_kerb), abs(d[0] - scene.road.left_kerb))
        assert 0.5 - 1e-3 <= kerb_gap <= 1.0 + 0.05, seed


def test_observed_turn_rate_warns_a_turning_cyclist_earlier():
    """The constant-velocity Kalman carries a clear recent heading change over the horizon:
    turn_across cyclists are warned earlier than with the turn ignored (the lean cue, which
    mostly calls these turns first, off: this is the heading's own rule)."""
    from dataclasses import replace
    from cyclist_state_ros.core.camera import tdcb_default_camera
    from cyclist_state_ros.core.collision_metrics import run_sequence
    from cyclist_state_ros.core.predictor_params import load_predictor_params
    from cyclist_state_ros.data.collision_eval_data import scene_truth, truth_to_sequence
    from cyclist_state_ros.data.synth.scenarios import sample_scene
    camera = tdcb_default_camera(2048, 1024)
    tracker_params, collision_params = load_predictor_params(None).with_filter('kalman')
    assert collision_params.use_observed_turn_rate
    leads = {True: [], False: []}
    for seed in range(6):
        truth = scene_truth(sample_scene('turn_across', seed, 60, 10.0, camera), camera)
        seq = truth_to_sequence(truth, camera, 1.0, 0.3, np.random.default_rng(seed))
        for use in (True, False):
            result = run_sequence(seq, tracker_params,
                                  replace(collision_params, use_observed_turn_rate=use,
                                          use_lean_turn_rate=False))
            (lead,) = result.lead_times.values()
            leads[use].append(-1.0 if lead is None else lead)
    assert sum(leads[True]) > sum(leads[False]) + 0.5, leads
    assert min(leads[True]) >= 1.0, leads


def test_range_buckets_split_newborn_from_settled_tracks():
    from cyclist_state_ros.core.collision_metrics import SequenceResult, summarize
    result = SequenceResult(name='s', scenario='crossing_clear', collides=False,
                            position_errors={0.0: [], 1.0: [3.0, 1.0, 0.2], 2.0: []},
                            position_ranges={0.0: [], 1.0: [45.0, 50.0, 12.0], 2.0: []},
                            position_ages={0.0: [], 1.0: [0.2, 1.5, 2.0], 2.0: []})
    far = summarize([result])['position_error_1s_by_range']['40-infm']
    assert far['samples'] == 2 and far['median_m'] == pytest.approx(2.0)
    assert far['samples_track_age_1s'] == 1 and far['median_m_track_age_1s'] == pytest.approx(1.0)


def test_probability_calibration_bins_the_predictions_against_what_happened():
    from cyclist_state_ros.core.collision_metrics import probability_calibration
    outcomes = [(0.0, False)] * 6 + [(0.05, True)] * 2 + [(0.55, True), (0.58, False)] \
        + [(1.0, True)] * 3
    calib = probability_calibration(outcomes)
    assert calib['samples'] == 13
    expected_brier = (2 * 0.95 ** 2 + 0.45 ** 2 + 0.58 ** 2) / 13
    assert calib['brier_score'] == pytest.approx(expected_brier)
    bins = calib['bins']
    assert [b['p_low'] for b in bins] == pytest.approx([k / 10 for k in range(10)])
    assert bins[0]['samples'] == 8 and bins[0]['observed_rate'] == pytest.approx(0.25)
    assert bins[0]['mean_probability'] == pytest.approx(0.0125)
    assert bins[5]['samples'] == 2 and bins[5]['observed_rate'] == pytest.approx(0.5)
    # A probability of 1 is in the last bin, not past it; empty bins say so.
    assert bins[9]['samples'] == 3 and bins[9]['mean_probability'] == pytest.approx(1.0)
    assert bins[3]['samples'] == 0 and bins[3]['observed_rate'] is None
    assert probability_calibration([]) == {'samples': 0, 'brier_score': None, 'bins': []}


def test_state_nees_is_the_error_in_the_covariance_metric():
    from cyclist_state_ros.core.collision_metrics import (SequenceResult, TrueCyclist, _nees,
                                                          summarize)
    from cyclist_state_ros.core.types import CyclistState
    replace = dataclasses.replace
    truth = TrueCyclist('c', 10.0, 2.0, 0.0, 3.0)  # heading 0: velocity (3, 0)
    cov = np.diag([0.25, 0.25, 0.04, 0.04])
    state = CyclistState('t', 10.5, 2.0, 3.2, 0.0, 0.0, 3.2, covariance=cov)
    position, velocity = 0.5 ** 2 / 0.25, 0.2 ** 2 / 0.04
    assert _nees(state, truth) == pytest.approx((position + velocity, position, velocity))
    assert _nees(replace(state, covariance=np.zeros((4, 4))), truth) is None
    assert _nees(replace(state, covariance=np.full((4, 4), np.nan)), truth) is None
    # Errors drawn from the covariance itself: a consistent filter's numbers.
    rng = np.random.default_rng(0)
    draws = rng.multivariate_normal(np.zeros(4), cov, 4000)
    nees = [_nees(CyclistState('t', 10.0 + d[0], 2.0 + d[1], 3.0 + d[2], d[3], 0.0, 3.0,
                               covariance=cov), truth) for d in draws]
    result = SequenceResult(name='s', scenario='crossing_clear', collides=False,
                            state_nees=nees)
    summary = summarize([result])['state_nees']
    assert summary['samples'] == 4000
    assert summary['state']['mean'] == pytest.approx(4.0, abs=0.15)
    assert summary['state']['median'] == pytest.approx(3.36, abs=0.15)
    for part in ('position', 'velocity'):
        assert summary[part]['mean'] == pytest.approx(2.0, abs=0.1)
        assert summary[part]['median'] == pytest.approx(1.39, abs=0.1)
    for part in ('state', 'position', 'velocity'):
        assert summary[part]['within_95'] == pytest.approx(0.95, abs=0.01)
    # A covariance twice the errors' std: the errors look four times too small.
    wide = [_nees(CyclistState('t', 10.0 + d[0], 2.0 + d[1], 3.0 + d[2], d[3], 0.0, 3.0,
                               covariance=4.0 * cov), truth) for d in draws]
    result = SequenceResult(name='s', scenario='crossing_clear', collides=False,
                            state_nees=wide)
    assert summarize([result])['state_nees']['state']['mean'] == pytest.approx(1.0, abs=0.05)
    assert summarize([])['state_nees']['position']['median'] is None


def test_a_run_records_each_prediction_with_its_outcome():
    pytest.importorskip('cyclist_state_ros.data.synth.scenarios')
    from cyclist_state_ros.core.camera import tdcb_default_camera
    from cyclist_state_ros.core.collision_metrics import run_sequence, summarize
    from cyclist_state_ros.data.collision_eval_data import scene_truth, truth_to_sequence
    from cyclist_state_ros.data.synth.scenarios import sample_scene
    camera = tdcb_default_camera(2048, 1024)
    tracker_params, collision_params = load_predictor_params(None).with_filter('kalman')
    truth = scene_truth(sample_scene('crossing_collision', 3, 60, 10.0, camera), camera)
    seq = truth_to_sequence(truth, camera, 1.0, 0.3, np.random.default_rng(3))
    (t_col,) = seq.collision_times.values()
    result = run_sequence(seq, tracker_params, collision_params)
    outcomes = result.probability_outcomes
    assert outcomes and len(result.state_nees) >= len(outcomes)
    # Each outcome is whether contact came within the horizon: the last ones before contact
    # are, with the predictor sure of it; the first (contact > 3 s away) are not.
    assert not outcomes[0][1] and outcomes[-1][1]
    assert outcomes[-1][0] > 0.9
    n_within = sum(hit for _, hit in outcomes)
    frame_dt = seq.frames[1].time - seq.frames[0].time
    assert n_within <= round(collision_params.horizon_s / frame_dt) + 1
    summary = summarize([result])
    assert summary['collision_probability_calibration']['samples'] == len(outcomes)
    assert summary['state_nees']['samples'] == len(result.state_nees)


def _first_warning(scene, filter_name, **collision_overrides):
    return next((t for t, level, _ in run_scene(scene, filter_name, **collision_overrides)
                 if level >= LEVEL_WARNING), None)


@pytest.mark.parametrize('filter_name', ['kalman', 'particle'])
def test_a_leaning_rider_turning_across_is_warned_before_its_heading_changes(filter_name):
    """An oncoming rider turns across the car's lane 2.4 s before contact: the lean shows the
    turn at once, the heading only after it has swung."""
    from collision_sim import turning_scene
    scene = turning_scene((55.0, 3.5), math.pi, 4.0, 8.0, turn_start=2.0, turn_rate=0.35,
                          duration=5.0, noise_px=1.0, seed=1)
    assert scene.collision_time == pytest.approx(4.4, abs=0.05)
    with_lean = _first_warning(scene, filter_name)
    without = _first_warning(scene, filter_name, use_lean_turn_rate=False)
    assert scene.collision_time - with_lean >= 1.8
    assert with_lean <= without - 0.2


@pytest.mark.parametrize('scenario, seed, filter_name', [
    ('same_direction', 10, 'kalman'), ('oncoming', 22, 'kalman'), ('oncoming', 213, 'kalman'),
    ('same_direction', 10, 'particle')])
def test_a_weaving_rider_is_not_a_turn(scenario, seed, filter_name):
    """Renderer riders whose weave swings their yaw rate by up to 1 rad/s (more than a turn's),
    seen from a new track on: no swing is taken for a turn toward the car. (same_direction_10
    reaches WARNING with lean_weave_frames 5 when a swing's heading change is not compared
    with the weave's earlier swings, lean_swing_gate 0.)"""
    from cyclist_state_ros.core.collision_metrics import run_sequence
    from cyclist_state_ros.data.collision_eval_data import synthetic_jobs
    seq = synthetic_jobs(1, seed, scenario, 60, 10.0, 2048, 1024, 1.0, 0.3,
                         np.random.default_rng(seed))[0]()
    assert not seq.collides
    tracker_params, collision_params = load_predictor_params().with_filter(filter_name)
    result = run_sequence(seq, tracker_params, collision_params)
    assert result.max_level <= LEVEL_CAUTION


def _canonical_sequence(name: str, seed: int):
    """A scene as `evaluate collision --synth 5 --seed SEED --scenario canonical` draws it (its
    pixel noise included)."""
    from cyclist_state_ros.data.collision_eval_data import noise_rng, synthetic_jobs
    jobs = synthetic_jobs(5, seed, 'canonical', 60, 10.0, 2048, 1024, 1.0, 0.3, noise_rng(seed))
    return {job.name: job for job in jobs}[name]()


def test_a_lean_turn_is_also_predicted_unbraked_and_the_more_alarming_kept(monkeypatch):
    """While the lean calls a turn, an observed deceleration may be the filtered speed's noise:
    the paths are also predicted without it and the more alarming prediction is kept. A rider
    turning across is warned of as if unbraked; one ahead in the car's lane who brakes hard in
    the turn is still warned of as braking."""
    from types import SimpleNamespace
    from cyclist_state_ros.core import collision

    def track(x: float, y: float, heading: float, speed: float, accel: float):
        def samples(n, rng):
            return MotionSamples(np.array([x, y]) + rng.normal(0.0, 0.1, (n, 2)),
                                 heading + rng.normal(0.0, 0.02, n), rng.normal(speed, 0.2, n),
                                 np.zeros(n))
        mean = MotionSamples(np.array([[x, y]]), np.array([heading]), np.array([speed]),
                             np.zeros(1))
        return SimpleNamespace(filter=SimpleNamespace(samples=samples, mean_motion=lambda: mean),
                               acceleration=lambda window: (accel, 0.1))

    def assess(rider, **overrides):
        return collision.assess(rider, EgoVehicle(), 9.0, 0.0,
                                dataclasses.replace(CollisionParams(), **overrides),
                                np.random.default_rng(0))

    lean_turn = collision.ObservedTurn(0.35, 0.05, replaces=False, from_lean=True)
    monkeypatch.setattr(collision, 'observed_turn_rate', lambda track, params: lean_turn)
    across, ahead = (25.0, 3.0, math.pi, 3.0), (12.0, 0.0, 0.0, 5.0)  # x, y, heading, speed
    for motion, decel, alarming in [(across, -1.2, 'unbraked'), (ahead, -3.0, 'braked')]:
        braked = assess(track(*motion, decel), lean_turn_checks_unbraked=False)
        unbraked = assess(track(*motion, 0.0))
        kept = assess(track(*motion, decel))
        expected = unbraked if alarming == 'unbraked' else braked
        assert (kept.probability, kept.time_to_collision) == (expected.probability,
                                                             expected.time_to_collision)
        np.testing.assert_array_equal(kept.path, expected.path)
        assert raw_level(kept.probability, kept.time_to_collision,
                         CollisionParams()) >= LEVEL_WARNING
        other = braked if alarming == 'unbraked' else unbraked
        assert raw_level(other.probability, other.time_to_collision,
                         CollisionParams()) < LEVEL_WARNING
        assert kept.alternatives == ((other.probability, other.time_to_collision),)
    # A turn the lean did not call (the heading slope's) keeps the braked prediction alone.
    monkeypatch.setattr(collision, 'observed_turn_rate',
                        lambda track, params: lean_turn._replace(from_lean=False))
    braked = assess(track(*across, -1.2), lean_turn_checks_unbraked=False)
    kept = assess(track(*across, -1.2))
    assert (kept.probability, kept.alternatives) == (braked.probability, ())


def test_a_lean_turn_is_not_held_back_by_the_speeds_noise():
    """turn_across_134: as the rider leans into the turn, the filtered speed dips by 0.5 m/s
    (pixel noise; without it there is no dip), which reads as 1.1-1.3 m/s^2 of braking at 3-5
    stds of the speed line's scatter and, carried alone, holds the warning back to 1.4 s before
    contact. (One noise draw: a tracker change may move these numbers for other reasons.)"""
    from cyclist_state_ros.core.collision_metrics import run_sequence
    seq = _canonical_sequence('turn_across_134', 130)
    tracker_params, collision_params = load_predictor_params().with_filter('kalman')
    assert collision_params.lean_turn_checks_unbraked

    def lead(params: CollisionParams) -> float:
        (lead_s,) = run_sequence(seq, tracker_params, params).lead_times.values()
        return lead_s
    assert lead(collision_params) >= 1.5
    assert lead(dataclasses.replace(collision_params, lean_turn_checks_unbraked=False)) < 1.5


def test_a_rider_braking_to_the_kerb_still_brakes_while_its_heading_settles():
    """kerb_stop_134: the track's heading settles by 20 deg while the rider brakes, so the heading
    slope shows a turn, but the lean does not: only a lean turn is also predicted unbraked (with
    the braking ignored for any observed turn this scene reached WARNING when measured)."""
    from cyclist_state_ros.core.collision_metrics import run_sequence
    seq = _canonical_sequence('kerb_stop_134', 130)
    assert not seq.collides
    tracker_params, collision_params = load_predictor_params().with_filter('kalman')
    assert run_sequence(seq, tracker_params, collision_params).max_level <= LEVEL_CAUTION


def test_a_heading_change_the_lean_does_not_show_is_not_carried():
    """A constant-velocity track: its heading slope alone would turn the paths, unless the lean,
    seen this frame, shows no such turn (a settling velocity, a weave's swing)."""
    from cyclist_state_ros.core.collision import observed_turn_rate
    from cyclist_state_ros.core.cyclist_association import TrackLife, TrackLifeParams
    from cyclist_state_ros.core.tracking import ConstantVelocityKalman, Track
    params = CollisionParams()
    track = Track(id='c', filter=ConstantVelocityKalman.__new__(ConstantVelocityKalman),
                  life=TrackLife(TrackLifeParams()))
    for k in range(8):
        track.heading_history.append((0.1 * k, 0.05 * k))  # 0.5 rad/s
    track.life.last_update_time = 0.7
    w, sigma, replaces, from_lean = observed_turn_rate(track, params)
    assert w == pytest.approx(0.5) and not replaces and not from_lean
    for k in range(8):
        track.lean_history.append((0.1 * k, 0.0, 0.05))
    assert observed_turn_rate(track, params)[0] == 0.0
    # A lean that shows the turn too (too young a track to call a lean turn): carried.
    track.lean_history.clear()
    for k in range(6, 8):
        track.lean_history.append((0.1 * k, 0.5, 0.05))
    assert observed_turn_rate(track, params)[0] == pytest.approx(0.5)


def test_a_young_tracks_heading_swing_is_carried_only_at_the_young_lean_rate():
    """A Kalman track whose lean is seen but has measured no weave yet cannot tell a swing of
    its heading from a turn any better than its lean: its heading slope is carried only at
    lean_young_min_rate, as a young lean turn is called (fresh multi_534's clear rider, weaving
    18 m ahead, was shown at WARNING for a 0.30 rad/s swing). Older tracks, tracks whose lean
    is not seen (side views) and lean_young_min_rate 0 keep the slope's own rules."""
    from types import SimpleNamespace
    from cyclist_state_ros.core.collision import ObservedTurn, observed_turn_rate
    from cyclist_state_ros.core.tracking import ConstantVelocityKalman, LeanTurn

    def track(slope: float, lean: LeanTurn):
        return SimpleNamespace(filter=ConstantVelocityKalman.__new__(ConstantVelocityKalman),
                               lean_turn_rate=lambda *_: lean,
                               turn_rate=lambda *_: (slope, 0.04))
    params = CollisionParams()
    assert params.lean_young_min_rate == pytest.approx(0.4)
    young = LeanTurn(omega=0.25, sigma=0.04)  # seen, no weave frames yet
    assert observed_turn_rate(track(0.3, young), params) == ObservedTurn()
    fast = LeanTurn(omega=0.35, sigma=0.04)  # under 0.4 itself: no young lean turn
    assert observed_turn_rate(track(0.45, fast), params) == ObservedTurn(pytest.approx(0.45),
                                                                         0.04)
    older = LeanTurn(omega=0.25, sigma=0.04, weave=0.05, weave_frames=8)
    assert observed_turn_rate(track(0.3, older), params) == ObservedTurn(pytest.approx(0.3), 0.04)
    unseen = LeanTurn()
    assert observed_turn_rate(track(0.3, unseen), params) == ObservedTurn(pytest.approx(0.3),
                                                                          0.04)
    never = CollisionParams(lean_young_min_rate=0.0)
    assert observed_turn_rate(track(0.3, young), never) == ObservedTurn(pytest.approx(0.3), 0.04)


def test_a_turning_filters_own_turn_within_the_weave_is_dropped():
    """The particle filter's turn state follows a weaving rider's swings: a turn rate inside the
    weave, or beyond what the lean shows, is replaced by none; a turn the lean shows is kept."""
    from types import SimpleNamespace
    from cyclist_state_ros.core.collision import ObservedTurn, observed_turn_rate
    from cyclist_state_ros.core.tracking import LeanTurn

    def track(own: float, lean: LeanTurn):
        motion = SimpleNamespace(omega=np.array([own]))
        return SimpleNamespace(filter=SimpleNamespace(mean_motion=lambda: motion),
                               lean_turn_rate=lambda *_: lean)
    params = CollisionParams()
    weaving = LeanTurn(omega=0.0, sigma=0.05, weave=0.2, weave_frames=15)  # gate 0.4 rad/s
    assert observed_turn_rate(track(0.3, weaving), params) == ObservedTurn(replaces=True)
    assert observed_turn_rate(track(0.6, weaving), params) == ObservedTurn(replaces=True)  # lean 0
    turning = LeanTurn(omega=0.3, sigma=0.2, weave=0.1, weave_frames=15)  # not clear alone
    assert observed_turn_rate(track(0.6, turning), params) == ObservedTurn()
    young = LeanTurn(omega=0.0, sigma=0.05, weave=0.2, weave_frames=3)  # weave not yet seen
    assert observed_turn_rate(track(0.3, young), params) == ObservedTurn()


def test_a_lean_turn_must_turn_the_heading_more_than_the_weaves_swings():
    """A lean yaw rate beyond the weave's spread is still a swing of it while the heading change
    of its run (swing) is not more than lean_swing_gate x the weave's largest swing; once its
    heading has turned more, it is a turn (a weave's swings alternate, a turn's keeps growing)."""
    from types import SimpleNamespace
    from cyclist_state_ros.core.collision import ObservedTurn, observed_turn_rate
    from cyclist_state_ros.core.tracking import LeanTurn

    def track(lean: LeanTurn):  # a turning filter (not constant velocity) turning at 0
        motion = SimpleNamespace(omega=np.array([0.0]))
        return SimpleNamespace(filter=SimpleNamespace(mean_motion=lambda: motion),
                               lean_turn_rate=lambda *_: lean)
    params = CollisionParams(lean_swing_gate=1.0)
    swinging = LeanTurn(omega=0.4, sigma=0.05, weave=0.12, weave_frames=12, swing=0.08,
                        weave_swing=0.10)
    assert observed_turn_rate(track(swinging), params)[0] == 0.0
    turning = LeanTurn(omega=0.4, sigma=0.05, weave=0.12, weave_frames=12, swing=0.12,
                       weave_swing=0.10)
    assert observed_turn_rate(track(turning), params) == ObservedTurn(
        pytest.approx(0.4), 0.05, replaces=True, from_lean=True)
    # lean_swing_gate 0: the rate rules alone, as before the swing was measured.
    assert observed_turn_rate(track(swinging), CollisionParams(lean_swing_gate=0.0))[0] == \
        pytest.approx(0.4)


def test_a_lean_turn_outlives_a_frame_without_a_lean():
    """A box's inscribed ellipse shows no lean: the update it makes leaves the turn the leans
    called standing for lean_max_age_s (0.25 s by default), not beyond, not with 0."""
    from types import SimpleNamespace
    from cyclist_state_ros.core.collision import observed_turn_rate
    from cyclist_state_ros.core.cyclist_association import TrackLife, TrackLifeParams
    from cyclist_state_ros.core.tracking import Track
    motion = SimpleNamespace(omega=np.array([0.0]))  # a turning filter turning at 0
    track = Track(id='cyclist_1', filter=SimpleNamespace(mean_motion=lambda: motion),
                  life=TrackLife(TrackLifeParams()))
    rates = np.concatenate([np.random.default_rng(0).normal(0.0, 0.03, 10), np.full(4, 0.45)])
    for k, w in enumerate(rates):
        track.lean_history.append((0.1 * k, float(w), 0.05))
    track.life.last_update_time = 1.3 + 0.1  # this frame's update showed no lean
    params = CollisionParams()
    assert params.lean_max_age_s == 0.25
    called = observed_turn_rate(track, params)
    assert called.from_lean and called.omega == pytest.approx(0.45)
    assert not observed_turn_rate(track, dataclasses.replace(params, lean_max_age_s=0.0)).from_lean
    track.life.last_update_time = 1.3 + 0.3
    assert not observed_turn_rate(track, params).from_lean


def test_a_young_tracks_clear_fast_lean_calls_a_turn():
    """A track born just before a turn has seen too little of the rider's weave for the weave
    rules (lean_weave_frames), and the turn's run of leans to one side keeps it so: a clear lean
    at lean_young_min_rate or faster calls the turn; a slower one, an unclear one, or any with
    the rule off (0) does not; a track that knows the weave is judged by the weave rules."""
    from types import SimpleNamespace
    from cyclist_state_ros.core.collision import ObservedTurn, observed_turn_rate
    from cyclist_state_ros.core.tracking import LeanTurn

    def track(lean: LeanTurn):  # a turning filter (not constant velocity) turning at 0
        motion = SimpleNamespace(omega=np.array([0.0]))
        return SimpleNamespace(filter=SimpleNamespace(mean_motion=lambda: motion),
                               lean_turn_rate=lambda *_: lean)
    params = CollisionParams(lean_young_min_rate=0.3, lean_weave_frames=5)
    young = LeanTurn(omega=0.4, sigma=0.1, weave=0.0, weave_frames=4, swing=0.15,
                     weave_swing=0.0)
    assert observed_turn_rate(track(young), params) == ObservedTurn(
        pytest.approx(0.4), 0.1, replaces=True, from_lean=True)
    slow = LeanTurn(omega=0.28, sigma=0.05, weave=0.0, weave_frames=4)
    assert observed_turn_rate(track(slow), params) == ObservedTurn()
    unclear = LeanTurn(omega=0.4, sigma=0.15, weave=0.0, weave_frames=4)  # < 3 stds
    assert observed_turn_rate(track(unclear), params) == ObservedTurn()
    assert observed_turn_rate(track(young), CollisionParams(lean_young_min_rate=0.0)) == \
        ObservedTurn()
    known_weave = LeanTurn(omega=0.4, sigma=0.1, weave=0.25, weave_frames=12, swing=0.15,
                           weave_swing=0.1)  # gate 2 x 0.25 = 0.5 rad/s: a swing of the weave
    assert observed_turn_rate(track(known_weave), params) == ObservedTurn(replaces=True)
    with pytest.raises(ValueError, match='lean_young_min_rate'):
        CollisionParams(lean_young_min_rate=2.5)


@pytest.mark.parametrize('min_lead', [1.0, 1.5])
def test_lead_counts_per_role_count_each_cyclist_once(min_lead):
    from cyclist_state_ros.core.collision_metrics import SequenceResult, summarize
    results = [SequenceResult(name='turn_across_1', scenario='turn_across', collides=True,
                              lead_times={'a': 1.2}, roles={'a': 'turn_across'}),
               SequenceResult(name='multi_1', scenario='multi', collides=True,
                              lead_times={'b': 1.7, 'c': None},
                              roles={'b': 'turn_across', 'c': 'crossing_collision'})]
    role = summarize(results, min_lead_s=min_lead)['per_collision_role']['turn_across']
    assert role['collisions'] == 2 and role['warned'] == 2
    assert role['warned_1.5s'] == 1
    assert role[f'warned_{min_lead:g}s'] == (2 if min_lead == 1.0 else 1)


def test_lean_parameters_that_could_never_call_a_lean_turn_are_refused():
    """lean_weave_frames counts frames within lean_weave_window: more than it can hold would
    silently switch the lean turn off; a lean_window of 0 would average the whole history."""
    with pytest.raises(ValueError, match='lean_weave_frames'):
        CollisionParams(lean_weave_window=8, lean_weave_frames=10)
    with pytest.raises(ValueError, match='lean_swing_gate'):
        CollisionParams(lean_swing_gate=-1.0)
    with pytest.raises(ValueError, match='lean_window'):
        CollisionParams(lean_window=0)
    CollisionParams(lean_weave_window=10, lean_weave_frames=10)


def test_evaluate_collision_table_names_each_recall_once(capsys):
    """--min-lead 1.5 is also the fixed 1.5 s column: one row, one count per cyclist."""
    pytest.importorskip('cyclist_state_ros.data.synth.scenarios')
    from cyclist_state_ros.cli import main
    assert main(['evaluate', 'collision', '--synth', '1', '--seed', '3', '--scenario',
                 'crossing_collision', '--filter', 'kalman', '--min-lead', '1.5']) == 0
    out = capsys.readouterr().out
    assert out.count('recall_at_1.5s_lead') == 1
    assert 'warned 1/1, 1 with >= 1.5 s lead' in out


def test_a_carried_speed_change_is_held_while_its_slope_keeps_its_sign(monkeypatch):
    """A braking rider's filtered speed plateaus for a few frames: the slope drops below
    accel_significance stds, but while it keeps the carried sign and accel_hold_significance
    stds the braking stays in the paths; a slope of the other sign, or one never carried, does
    not move the mean."""
    from types import SimpleNamespace
    from cyclist_state_ros.core import collision

    def rider(accel: float, accel_sigma: float):
        def samples(n, rng):
            return MotionSamples(np.array([12.0, 0.0]) + rng.normal(0.0, 0.1, (n, 2)),
                                 rng.normal(0.0, 0.02, n), rng.normal(4.0, 0.2, n), np.zeros(n))
        mean = MotionSamples(np.array([[12.0, 0.0]]), np.zeros(1), np.array([4.0]), np.zeros(1))
        return SimpleNamespace(filter=SimpleNamespace(samples=samples, mean_motion=lambda: mean),
                               acceleration=lambda window: (accel, accel_sigma))

    monkeypatch.setattr(collision, 'observed_turn_rate',
                        lambda track, params: collision.ObservedTurn(0.0, 0.0, False, False))
    params = CollisionParams()
    assert params.accel_hold_significance < params.accel_significance

    def assess(track, speed_change, **overrides):
        return collision.assess(track, EgoVehicle(), 0.0, 0.0,
                                dataclasses.replace(params, **overrides),
                                np.random.default_rng(0), speed_change)

    clear = assess(rider(-1.2, 0.2), 0)
    assert clear.speed_change == -1  # 6 stds: carried
    plateau = rider(-0.4, 0.2)  # 2 stds
    held, not_carried_before = assess(plateau, -1), assess(plateau, 0)
    assert held.speed_change == -1 and not_carried_before.speed_change == 0
    assert assess(plateau, +1).speed_change == 0
    assert assess(plateau, -1, accel_hold_significance=3.0).speed_change == 0
    assert assess(rider(-0.1, 0.2), -1).speed_change == 0  # half a std: let go
    # The held braking stops the rider short of where the unheld paths take it.
    assert held.path[-1, 0] < not_carried_before.path[-1, 0]
    # The predictor hands each track's carried sign to its next frame, and forgets it with the
    # track.
    predictor = CollisionPredictor(EgoVehicle(), params)

    def path_end(track_id: str, track) -> float:
        track.id, track.updates = track_id, 20
        track.filter.mean_cov = lambda: (np.zeros(4), np.eye(4) * 0.01)
        (warning,) = predictor.warnings(0.0, [track], 0.0, 0.0)
        return float(warning.predicted_path[-1, 0])
    assert path_end('a', plateau) == pytest.approx(not_carried_before.path[-1, 0])
    path_end('a', rider(-1.2, 0.2))
    assert path_end('a', plateau) == pytest.approx(held.path[-1, 0])
    predictor.warnings(0.0, [], 0.0, 0.0)
    assert path_end('a', plateau) == pytest.approx(not_carried_before.path[-1, 0])
