"""Wheel-detector training: data readers, crops, loss going down, checkpoint resume, Ctrl-C, CLI."""
import json
import math
from pathlib import Path

import cv2
import numpy as np
import pytest
import torch

from cyclist_state_ros.cli import main as cli_main
from cyclist_state_ros.core.camera import camera_to_tdcb_json, tdcb_default_camera
from cyclist_state_ros.core.types import Ellipse, WHEEL_FRONT, WHEEL_REAR
from cyclist_state_ros.core.wheel_detector import WheelDetector, to_tensor
from cyclist_state_ros.data.groundtruth import (CyclistTruth, EgoTruth, FrameTruth, SequenceTruth,
                                                WheelTruth, ground_truth_path, write_ground_truth)
from cyclist_state_ros.data.tdcb import tdcb_path
from cyclist_state_ros.data.via import ViaImage, ViaRegion, write_via
from cyclist_state_ros.training.wheel_data import (AugmentSettings, CropSampler,
                                                   read_training_source, split_by_group)
from cyclist_state_ros.training.wheel_targets import encode_batch, wheel_loss
from cyclist_state_ros.training import wheel_trainer
from cyclist_state_ros.training.wheel_trainer import (TrainRun, TrainSettings, load_checkpoint,
                                                      new_state, run_training, train_steps)


def draw_bicycle(img: np.ndarray, rear: Ellipse, front: Ellipse) -> None:
    """Two dark tyres, a frame between them: just enough structure for a detector to learn."""
    for e in (rear, front):
        cv2.ellipse(img, (round(e.center_x), round(e.center_y)),
                    (round(e.semi_major), round(e.semi_minor)), math.degrees(e.angle), 0, 360,
                    (25, 25, 25), max(2, round(e.semi_major / 5)))
    top = (round((rear.center_x + front.center_x) / 2), round(rear.center_y - rear.semi_major))
    for e in (rear, front):
        cv2.line(img, (round(e.center_x), round(e.center_y)), top, (40, 40, 160), 2)


def bicycle_scene(rng: np.random.Generator, width: int = 256, height: int = 128):
    img = rng.normal(140, 25, (height, width, 3)).clip(0, 255).astype(np.uint8)
    r = rng.uniform(10, 22)
    x = rng.uniform(r + 2, width - 4 * r - 2)
    y = rng.uniform(r + 2, height - r - 2)
    rear, front = Ellipse(x, y, r, r * 0.9, 1.57), Ellipse(x + 2.8 * r, y, r, r * 0.9, 1.57)
    draw_bicycle(img, rear, front)
    return img, rear, front


@pytest.fixture(scope='module')
def via_folder(tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp('via_bikes')
    rng = np.random.default_rng(0)
    images = {}
    for i in range(10):
        img, rear, front = bicycle_scene(rng)
        name = f'bike_{i}.png'
        cv2.imwrite(str(folder / name), img)
        images[name] = ViaImage((folder / name).stat().st_size,
                                [ViaRegion.from_ellipse(rear, WHEEL_REAR),
                                 ViaRegion.from_ellipse(front, WHEEL_FRONT)])
    write_via(folder / 'via_region_data.json', images)
    return folder


def small_settings(**kw) -> TrainSettings:
    augment = AugmentSettings(crop_width=128, crop_height=64, reference_width=256,
                              sigma_min=0.8, sigma_max=1.2)
    defaults = dict(steps=40, batch=4, warmup_steps=5, checkpoint_every=10, augment=augment,
                    inference_sigma=1.0, val_max_images=4)
    defaults.update(kw)
    return TrainSettings(**defaults)


def test_via_reader_and_split(via_folder):
    images = read_training_source(via_folder)
    assert len(images) == 10 and all(im.n_wheels == 2 for im in images)
    assert set(images[0].wheel) == {WHEEL_FRONT, WHEEL_REAR}
    assert np.all(np.isnan(images[0].group_centers))  # VIA has no cyclist grouping
    train, val = split_by_group(images, 0.2, seed=1)
    assert len(val) == 2 and not {im.path for im in train} & {im.path for im in val}
    with pytest.raises(ValueError, match='val_fraction'):
        split_by_group(images, 1.0, 0)
    with pytest.raises(FileNotFoundError, match='not found'):
        read_training_source(via_folder / 'nope')


def test_synthetic_root_reader_pairs_wheels_of_one_cyclist(tmp_path):
    cam = tdcb_default_camera(256, 128)
    rear, front = Ellipse(50, 60, 12, 10, 1.5), Ellipse(90, 61, 12, 10, 1.5)
    wheels = [WheelTruth('cyclist_1', WHEEL_REAR, rear, 0.9),
              WheelTruth('cyclist_1', WHEEL_FRONT, front, 0.3),
              WheelTruth('cyclist_2', WHEEL_FRONT, Ellipse(200, 60, 8, 7, 1.5), 1.0)]
    frame = FrameTruth(frame=7, time=0.0, ego=EgoTruth(0, 0, 0, 5, 0),
                       cyclists=[CyclistTruth('cyclist_1', 10, 1, 0, 0, 0, 0, 0.7, 1.1)],
                       wheels=wheels)
    truth = SequenceTruth(sequence='synth_0001', scenario='crossing', seed=1, fps=10,
                          image_width=256, image_height=128, camera=camera_to_tdcb_json(cam),
                          ego_vehicle={}, frames=[frame])
    write_ground_truth(ground_truth_path(tmp_path, 'train', 'synth_0001'), truth)
    image_path = tdcb_path(tmp_path, 'leftImg8bit', 'train', 'synth_0001', 7)
    image_path.parent.mkdir(parents=True)
    cv2.imwrite(str(image_path), np.zeros((128, 256, 3), np.uint8))
    [image] = read_training_source(tmp_path)
    assert image.path == image_path
    np.testing.assert_allclose(image.group_centers[0], [70, 60.5])
    np.testing.assert_allclose(image.group_centers[1], [70, 60.5])
    assert np.all(np.isnan(image.group_centers[2]))  # its mate is not in the frame
    np.testing.assert_allclose(image.visible, [0.9, 0.3, 1.0])
    image_path.unlink()
    with pytest.raises(FileNotFoundError, match='missing'):
        read_training_source(tmp_path)


def test_crops_keep_labels_on_the_wheels(via_folder):
    images = read_training_source(via_folder)
    settings = small_settings().augment
    settings.color = settings.haze = settings.blur = settings.noise = settings.jpeg = 0.0
    # Down to 1/5 scale: crops then come from 1/2- and 1/4-size JPEG decodes of the cached image.
    settings.sigma_min = 0.2
    sampler = CropSampler(images, settings)
    rng = np.random.default_rng(3)
    checked = 0
    for _ in range(60):
        crop, labels = sampler.sample(rng)
        assert crop.shape == (64, 128, 3)
        for box, ign in zip(labels.boxes, labels.ignore):
            if ign:
                continue
            # The tyre ring is dark: the box's border band must be darker than the background.
            x0, y0, x1, y1 = (int(round(v)) for v in box)
            ring = crop[max(0, y0):y1, max(0, x0):x1].astype(float)
            if min(x1 - x0, y1 - y0) >= 4:
                assert ring.mean() < 125, (box, ring.mean())
            checked += 1
    assert checked > 10


@pytest.mark.parametrize('flip, sigma', [(0.0, 1.0), (1.0, 1.0), (0.0, 0.45), (1.0, 0.45),
                                          (1.0, 1.7)])
def test_crop_labels_stay_centred_on_thin_wheels(tmp_path, flip, sigma):
    """An edge-on wheel is 1-3 px wide: labels (pixel-index coordinates, like the ground truth)
    must follow the pixels through scaling and mirroring to a small fraction of a pixel."""
    from cyclist_state_ros.training.wheel_data import LabelledImage

    img = np.zeros((128, 256, 3), np.uint8)
    img[54:74, 100:104] = 255  # columns 100..103: box x 100..103 in index coordinates
    path = tmp_path / 'stripe.png'
    cv2.imwrite(str(path), img)
    image = LabelledImage(path, 'stripe', np.array([[100.0, 54.0, 103.0, 73.0]]),
                          np.array([WHEEL_FRONT]), np.full((1, 2), np.nan), np.ones(1))
    settings = AugmentSettings(crop_width=128, crop_height=64, reference_width=256,
                               sigma_min=sigma, sigma_max=sigma, wheel_focus=1.0, flip=flip,
                               color=0.0, haze=0.0, gray=0.0, blur=0.0, noise=0.0, jpeg=0.0)
    sampler = CropSampler([image], settings)
    rng = np.random.default_rng(1)
    checked = 0
    for _ in range(20):
        crop, labels = sampler.sample(rng)
        box = labels.boxes[0]
        if labels.ignore[0] or box[0] < 2 or box[2] > crop.shape[1] - 3:
            continue
        row = crop[int(box[1] + box[3]) // 2].astype(float).sum(axis=1)
        centroid = float((row * np.arange(len(row))).sum() / row.sum())
        assert abs(centroid - (box[0] + box[2]) / 2) < 0.1, (centroid, box)
        checked += 1
    assert checked >= 5


@pytest.mark.parametrize('thin_focus', [0.0, 9.0])
def test_thin_focus_centres_crops_on_edge_on_wheels(tmp_path, thin_focus):
    """--thin-focus W makes a crop centre on a near-edge-on wheel 1 + W times as often as on a
    side-view one (here one of each: 1/2 of the crops without it, 10/11 with W = 9)."""
    from cyclist_state_ros.training.wheel_data import LabelledImage

    path = tmp_path / 'wide.png'
    cv2.imwrite(str(path), np.zeros((64, 2048, 3), np.uint8))
    boxes = np.array([[100.0, 20.0, 140.0, 59.0], [1900.0, 20.0, 1903.0, 59.0]])  # side, edge-on
    image = LabelledImage(path, 'two', boxes, np.array([WHEEL_FRONT, WHEEL_REAR]),
                          np.full((2, 2), np.nan), np.ones(2))
    settings = AugmentSettings(crop_width=128, crop_height=64, reference_width=2048,
                               sigma_min=1.0, sigma_max=1.0, wheel_focus=1.0, flip=0.0,
                               thin_focus=thin_focus)
    sampler = CropSampler([image], settings)
    rng = np.random.default_rng(3)
    n = 400
    # A crop 128 px wide holds one of the two wheels, 1800 px apart.
    on_thin = 0
    for _ in range(n):
        _, labels = sampler.sample(rng)
        widths = labels.boxes[:, 2] - labels.boxes[:, 0]
        on_thin += int(len(widths) > 0 and widths.max() < 10)
    expected = (1 + thin_focus) / (2 + thin_focus)
    assert abs(on_thin / n - expected) < 0.07, (on_thin / n, expected)


def _fixed_batch(images, settings, seed=5):
    sampler = CropSampler(images, settings.augment)
    rng = np.random.default_rng(seed)
    crops, labels = zip(*(sampler.sample(rng) for _ in range(8)))
    a = settings.augment
    return to_tensor(np.stack(crops)), encode_batch(list(labels), a.crop_height // 4,
                                                    a.crop_width // 4)


def test_a_few_steps_reduce_the_loss(via_folder):
    images = read_training_source(via_folder)
    settings = small_settings(steps=60, lr=4e-3)
    x, targets = _fixed_batch(images, settings)
    state = new_state(settings)

    def loss_now() -> float:
        state.model.eval()
        with torch.no_grad():
            return float(wheel_loss(state.model(x), targets).total)

    before = loss_now()
    train_steps(state, CropSampler(images, settings.augment), settings,
                np.random.default_rng(0), settings.steps, progress=False)
    after = loss_now()
    assert after < 0.6 * before, (before, after)


def test_resume_continues_exactly(via_folder, tmp_path):
    images = read_training_source(via_folder)
    settings = small_settings(steps=8, checkpoint_every=4)
    straight = TrainRun(images[:8], [], ['x'], tmp_path / 'straight', settings)
    run_training(straight, progress=False)
    # Stop after 4 steps, then resume to 8.
    first = TrainRun(images[:8], [], ['x'], tmp_path / 'split', small_settings(steps=4))
    run_training(first, progress=False)
    second = TrainRun(images[:8], [], ['x'], tmp_path / 'split', settings,
                      resume=tmp_path / 'split' / 'checkpoint.pt')
    record = run_training(second, progress=False)
    assert record['steps_done'] == 8
    assert [(r['from_step'], r['to_step']) for r in record['runs']] == [(0, 4), (4, 8)]
    a, _ = load_checkpoint(tmp_path / 'straight' / 'checkpoint.pt', settings)
    b, _ = load_checkpoint(tmp_path / 'split' / 'checkpoint.pt', settings)
    for (name, pa), pb in zip(a.model.state_dict().items(), b.model.state_dict().values()):
        assert torch.allclose(pa.float(), pb.float(), atol=1e-5), name


def test_a_killed_run_is_recorded_up_to_its_last_checkpoint(via_folder, tmp_path):
    from cyclist_state_ros.training.wheel_trainer import save_checkpoint

    settings = small_settings(steps=4)
    state = new_state(settings)
    state.step = 3
    # What a periodic checkpoint of a run that was then killed (SIGKILL, power loss) holds.
    state.runs = [{'command': 'cyclist-state train ...', 'from_step': 0, 'to_step': None}]
    save_checkpoint(tmp_path / 'checkpoint.pt', state, settings, np.random.default_rng(0))
    loaded, _ = load_checkpoint(tmp_path / 'checkpoint.pt', settings)
    assert loaded.runs[-1]['to_step'] == 3 and 'killed' in loaded.runs[-1]['ended']


def test_ctrl_c_saves_checkpoint_and_partial_model(via_folder, tmp_path, monkeypatch):
    images = read_training_source(via_folder)
    settings = small_settings(steps=50)
    original = CropSampler.sample
    calls = {'n': 0}

    def interrupting(self, rng):
        calls['n'] += 1
        if calls['n'] > 3 * settings.batch:  # during the 4th step
            raise KeyboardInterrupt
        return original(self, rng)

    monkeypatch.setattr(CropSampler, 'sample', interrupting)
    with pytest.raises(KeyboardInterrupt):
        run_training(TrainRun(images, [], ['x'], tmp_path, settings), progress=False)
    state, _ = load_checkpoint(tmp_path / 'checkpoint.pt', settings)
    assert state.step == 3
    config = json.loads((tmp_path / 'wheel_detector.json').read_text())
    assert config['training']['interrupted'] is True and config['training']['steps_done'] == 3
    WheelDetector(tmp_path / 'wheel_detector.pt')  # the partial model loads


def test_bad_checkpoint_is_named(tmp_path):
    bad = tmp_path / 'checkpoint.pt'
    bad.write_bytes(b'not a checkpoint')
    with pytest.raises(ValueError, match='checkpoint'):
        load_checkpoint(bad, small_settings())


def test_train_command_writes_weights_and_record(via_folder, tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(wheel_trainer, 'TrainSettings',
                        lambda **kw: small_settings(**{k: v for k, v in kw.items()
                                                       if k not in ('augment',)}))
    out = tmp_path / 'model'
    rc = cli_main(['train', '--data', str(via_folder), '--out', str(out), '--steps', '6',
                   '--base-scale', '1.0', '--scale-range', '0.8', '1.2',
                   '--batch', '2', '--val-fraction', '0.2', '--no-progress'])
    assert rc == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary['steps'] == 6
    config = json.loads((out / 'wheel_detector.json').read_text())
    training = config['training']
    assert training['steps_done'] == 6 and training['seed'] == 0 and training['val_images'] == 2
    assert training['data'] == [str(via_folder)] and 'git_commit' in training
    assert set(training['validation']) >= {'precision', 'recall', 'f1'}
    assert config['inference']['nominal_input_width'] == 256
    detector = WheelDetector(out / 'wheel_detector.pt')
    assert detector.settings.nominal_input_width == 256
    assert (out / 'wheel_detector.pt').stat().st_size < 20e6
    rc = cli_main(['train', '--data', str(tmp_path / 'missing'), '--out', str(out)])
    assert rc == 2
