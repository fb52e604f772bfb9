"""The wheel-detector training loop: steps of augmented crops, EMA weights, checkpoints, validation.

Everything a run needs to continue lives in {out}/checkpoint.pt (model, EMA, optimizer, step, RNG
states, elapsed time), written every `checkpoint_every` steps, at the end and on Ctrl-C; `resume`
continues from it bit for bit in the schedule. The product of a run is {out}/wheel_detector.pt
(EMA weights) + {out}/wheel_detector.json (architecture, inference defaults, training record).
"""
from __future__ import annotations

import copy
from dataclasses import asdict, dataclass, field
import datetime
import json
import math
from pathlib import Path
import pickle
import platform
import subprocess
import time

import numpy as np
import torch

from cyclist_state_ros.core.wheel_detector import DetectorSettings, WheelDetector, to_tensor
from cyclist_state_ros.core.wheel_metrics import PrecisionRecall, match_boxes
from cyclist_state_ros.core.wheel_model import STRIDE, WheelNet, WheelNetConfig, count_parameters
from cyclist_state_ros.training.wheel_data import (AugmentSettings, CropSampler, ImageCache,
                                                   LabelledImage)
from cyclist_state_ros.training.wheel_targets import encode_batch, wheel_loss

CHECKPOINT_NAME = 'checkpoint.pt'
WEIGHTS_NAME = 'wheel_detector.pt'
CONFIG_NAME = 'wheel_detector.json'
FORMAT = 'cyclist_state_ros wheel detector v1'


@dataclass
class TrainSettings:
    steps: int = 6000
    batch: int = 16
    lr: float = 3e-3
    weight_decay: float = 1e-4
    warmup_steps: int = 200
    ema_decay: float = 0.998
    seed: int = 0
    threads: int = 1
    checkpoint_every: int = 500
    val_max_images: int = 300
    inference_sigma: float = 0.5  # base-pass scale the detector is configured for (1024 / 2048)
    band_factor: float = 1.5  # horizon-band pass scale / base scale in the written config
    thresholds: tuple[float, ...] = (0.3, 0.4, 0.5, 0.6, 0.7)  # score thresholds tried on val
    eval_min_height_px: float = 10.0  # in reference_width-wide frame px; smaller truths ignored
    architecture: WheelNetConfig = field(default_factory=WheelNetConfig)
    augment: AugmentSettings = field(default_factory=AugmentSettings)

    def validate(self) -> None:
        if self.steps < 1:
            raise ValueError(f'steps must be >= 1, got {self.steps}')
        if self.batch < 1:
            raise ValueError(f'batch must be >= 1, got {self.batch}')
        if not self.lr > 0:
            raise ValueError(f'lr must be > 0, got {self.lr}')
        if self.threads < 1:
            raise ValueError(f'threads must be >= 1, got {self.threads}')
        a = self.augment
        if a.crop_width % 32 or a.crop_height % 32:
            raise ValueError(f'crop size must be a multiple of 32, got {a.crop_width}x{a.crop_height}')

    def to_dict(self) -> dict:
        d = asdict(self)
        d['architecture'] = self.architecture.to_dict()
        d['augment'] = self.augment.to_dict()
        return d


def learning_rate(step: int, s: TrainSettings) -> float:
    """Linear warm-up, then cosine decay to 2% of the peak (a function of the step: resumable)."""
    if step < s.warmup_steps:
        return s.lr * (step + 1) / s.warmup_steps
    t = (step - s.warmup_steps) / max(1, s.steps - s.warmup_steps)
    return s.lr * (0.02 + 0.98 * 0.5 * (1 + math.cos(math.pi * min(1.0, t))))


def git_commit(repo_dir: Path) -> str | None:
    try:
        out = subprocess.run(['git', '-C', str(repo_dir), 'rev-parse', 'HEAD'], capture_output=True,
                             text=True, timeout=5)
        return out.stdout.strip() or None if out.returncode == 0 else None
    except (OSError, subprocess.SubprocessError):
        return None


def eval_truth(image: LabelledImage, augment: AugmentSettings, min_height_ref_px: float,
               width: int) -> tuple[np.ndarray, np.ndarray]:
    """(boxes, ignore) of one image's truth under the evaluation protocol."""
    ref_scale = augment.reference_width / width
    heights = (image.boxes[:, 3] - image.boxes[:, 1]) * ref_scale
    ignore = (image.visible < augment.min_visible) | (heights < min_height_ref_px)
    return image.boxes, ignore


def evaluate_detector(detector: WheelDetector, images: list[LabelledImage],
                      settings: TrainSettings, cache: ImageCache | None = None,
                      progress: bool = False) -> dict:
    """Precision / recall / F1 at IoU 0.5 (+ front/rear accuracy of matched wheels) on images."""
    import cv2
    from tqdm import tqdm

    pr = PrecisionRecall()
    fr_right = fr_known = 0
    grouped_right = grouped_known = 0
    times = []
    for image in tqdm(images, desc='validate', unit='img', disable=not progress, leave=False):
        frame = cv2.imread(str(image.path), cv2.IMREAD_COLOR)
        if frame is None:
            raise ValueError(f'{image.path}: not a readable image')
        t0 = time.perf_counter()
        dets = detector.detect(frame, 'bgr8')
        times.append(time.perf_counter() - t0)
        boxes, ignore = eval_truth(image, settings.augment, settings.eval_min_height_px,
                                   frame.shape[1])
        det_boxes = np.array([[d.x_min, d.y_min, d.x_max, d.y_max] for d in dets]).reshape(-1, 4)
        match = match_boxes(det_boxes, np.array([d.score for d in dets]), boxes, ignore)
        pr.add(match.true_positives, match.false_positives, match.false_negatives)
        for d_i, g_i, _ in match.pairs:
            if image.wheel[g_i] != 0 and dets[d_i].wheel != 0:
                fr_known += 1
                fr_right += int(dets[d_i].wheel == image.wheel[g_i])
        # Grouping: matched pairs of one cyclist (same truth centre) get one cyclist_index.
        by_center: dict[tuple, list[int]] = {}
        for d_i, g_i, _ in match.pairs:
            c = image.group_centers[g_i]
            if np.all(np.isfinite(c)):
                by_center.setdefault((round(c[0], 3), round(c[1], 3)), []).append(d_i)
        for members in by_center.values():
            if len(members) == 2:
                grouped_known += 1
                grouped_right += int(dets[members[0]].cyclist_index
                                     == dets[members[1]].cyclist_index)
    result = pr.to_dict()
    result.update({
        'n_images': len(images),
        'front_rear_accuracy': fr_right / fr_known if fr_known else None,
        'front_rear_labelled': fr_known,
        'pairing_accuracy': grouped_right / grouped_known if grouped_known else None,
        'pairs': grouped_known,
        'median_ms': 1000 * float(np.median(times)) if times else None,
        'protocol': f'IoU >= 0.5; truths with visible_fraction < {settings.augment.min_visible} '
                    f'or box height < {settings.eval_min_height_px} px (at '
                    f'{settings.augment.reference_width} px frame width) ignored'})
    return result


@dataclass
class TrainState:
    model: WheelNet
    ema: WheelNet
    optimizer: torch.optim.Optimizer
    step: int = 0
    elapsed_s: float = 0.0
    history: list = field(default_factory=list)
    runs: list = field(default_factory=list)  # one entry per train/resume command, in order


def _update_ema(ema: WheelNet, model: WheelNet, decay: float) -> None:
    with torch.no_grad():
        for e, m in zip(ema.state_dict().values(), model.state_dict().values()):
            if e.dtype.is_floating_point:
                e.mul_(decay).add_(m.detach(), alpha=1 - decay)
            else:
                e.copy_(m)


def save_checkpoint(path: Path, state: TrainState, settings: TrainSettings,
                    rng: np.random.Generator) -> None:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    blob = {'format': FORMAT, 'architecture': settings.architecture.to_dict(),
            'state_dict': state.model.state_dict(), 'ema_state_dict': state.ema.state_dict(),
            'optimizer': state.optimizer.state_dict(), 'step': state.step,
            'elapsed_s': state.elapsed_s, 'history': state.history,
            'settings': json.dumps(settings.to_dict()), 'runs': json.dumps(state.runs),
            'numpy_rng': json.dumps(rng.bit_generator.state),
            'torch_rng': torch.get_rng_state()}
    tmp = path.with_name(path.name + '.tmp')
    torch.save(blob, tmp)
    tmp.replace(path)  # atomic: Ctrl-C during the save never leaves a broken checkpoint


def load_checkpoint(path: Path, settings: TrainSettings) -> tuple[TrainState, np.random.Generator]:
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f'{path}: checkpoint not found')
    try:
        blob = torch.load(path, map_location='cpu', weights_only=True)
        arch = WheelNetConfig.from_dict(blob['architecture'])
        if arch != settings.architecture:
            raise ValueError(f'architecture {arch} differs from the requested {settings.architecture}')
        state = new_state(settings)
        state.model.load_state_dict(blob['state_dict'])
        state.ema.load_state_dict(blob['ema_state_dict'])
        state.optimizer.load_state_dict(blob['optimizer'])
        state.step = int(blob['step'])
        state.elapsed_s = float(blob['elapsed_s'])
        state.history = list(blob['history'])
        state.runs = json.loads(blob.get('runs', '[]')) or [
            {'command': 'unrecorded (checkpoint predates run records)', 'from_step': 0,
             'to_step': state.step}]
        if state.runs and state.runs[-1].get('to_step') is None:
            # That run was killed without a clean stop: it got as far as this periodic checkpoint.
            state.runs[-1]['to_step'] = state.step
            state.runs[-1]['ended'] = 'killed; continued from its last periodic checkpoint'
        rng = np.random.default_rng()
        rng.bit_generator.state = json.loads(blob['numpy_rng'])
        torch.set_rng_state(blob['torch_rng'])
    except (KeyError, RuntimeError, TypeError, EOFError, pickle.UnpicklingError) as exc:
        raise ValueError(f'{path}: not a wheel-detector checkpoint ({type(exc).__name__}: '
                         f'{exc})') from None
    return state, rng


def new_state(settings: TrainSettings) -> TrainState:
    torch.manual_seed(settings.seed)
    model = WheelNet(settings.architecture)
    ema = copy.deepcopy(model)
    for p in ema.parameters():
        p.requires_grad_(False)
    # No weight decay on BN and biases (standard; decaying them only hurts small nets).
    decay, no_decay = [], []
    for name, p in model.named_parameters():
        (no_decay if p.ndim <= 1 else decay).append(p)
    optimizer = torch.optim.AdamW([{'params': decay, 'weight_decay': settings.weight_decay},
                                   {'params': no_decay, 'weight_decay': 0.0}], lr=settings.lr)
    return TrainState(model=model, ema=ema, optimizer=optimizer)


def train_steps(state: TrainState, sampler: CropSampler, settings: TrainSettings,
                rng: np.random.Generator, until_step: int, on_checkpoint=None,
                progress: bool = True) -> None:
    """Run optimisation steps up to until_step (exclusive). Ctrl-C propagates after the caller's
    checkpoint hook has a consistent state (the step counter only moves after a full update)."""
    from tqdm import tqdm

    s = settings
    a = s.augment
    grid_h, grid_w = a.crop_height // STRIDE, a.crop_width // STRIDE
    state.model.train()
    bar = tqdm(total=until_step, initial=state.step, desc='train', unit='step',
               disable=not progress, dynamic_ncols=True)
    smooth = None
    try:
        while state.step < until_step:
            t0 = time.perf_counter()
            crops, labels = zip(*(sampler.sample(rng) for _ in range(s.batch)))
            x = to_tensor(np.stack(crops))
            targets = encode_batch(list(labels), grid_h, grid_w)
            for group in state.optimizer.param_groups:
                group['lr'] = learning_rate(state.step, s)
            out = state.model(x)
            loss = wheel_loss(out, targets)
            if not torch.isfinite(loss.total):
                raise FloatingPointError(f'loss became {float(loss.total)} at step {state.step}')
            state.optimizer.zero_grad(set_to_none=True)
            loss.total.backward()
            torch.nn.utils.clip_grad_norm_(state.model.parameters(), 5.0)
            state.optimizer.step()
            _update_ema(state.ema, state.model, min(s.ema_decay, (1 + state.step) / (10 + state.step)))
            state.step += 1
            state.elapsed_s += time.perf_counter() - t0
            value = float(loss.total.detach())
            smooth = value if smooth is None else 0.98 * smooth + 0.02 * value
            if state.step % 50 == 0 or state.step == until_step:
                state.history.append({'step': state.step, 'loss': smooth, 'heatmap': loss.heatmap,
                                      'size': loss.size, 'offset': loss.offset,
                                      'front': loss.front, 'group': loss.group,
                                      'elapsed_s': round(state.elapsed_s, 1)})
            bar.update(1)
            bar.set_postfix(loss=f'{smooth:.3f}', hm=f'{loss.heatmap:.3f}',
                            lr=f'{learning_rate(state.step - 1, s):.1e}')
            if on_checkpoint and s.checkpoint_every and state.step % s.checkpoint_every == 0:
                on_checkpoint()
    finally:
        bar.close()


def write_model(out_dir: Path, state: TrainState, settings: TrainSettings, record: dict,
                inference: DetectorSettings) -> tuple[Path, Path]:
    """{out}/wheel_detector.pt (EMA weights only) + {out}/wheel_detector.json."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    weights = out_dir / WEIGHTS_NAME
    tmp = weights.with_name(weights.name + '.tmp')
    torch.save({'format': FORMAT, 'architecture': settings.architecture.to_dict(),
                'state_dict': state.ema.state_dict()}, tmp)
    tmp.replace(weights)
    config = {'format': FORMAT, 'architecture': settings.architecture.to_dict(),
              'parameters': count_parameters(state.ema),
              'inference': asdict(inference), 'training': record}
    config_path = out_dir / CONFIG_NAME
    config_path.write_text(json.dumps(config, indent=2, default=str) + '\n')
    return weights, config_path


@dataclass
class TrainRun:
    """Inputs of one `cyclist-state train` run (what the JSON record describes)."""

    train_images: list[LabelledImage]
    val_images: list[LabelledImage]
    sources: list[str]
    out_dir: Path
    settings: TrainSettings
    resume: Path | None = None
    command: str = ''
    val_fraction: float = 0.1


def run_training(run: TrainRun, progress: bool = True) -> dict:
    """Train (or resume), validate, write the model; returns the training record.

    Ctrl-C: saves the checkpoint, writes the model trained so far (marked interrupted) and
    re-raises KeyboardInterrupt.
    """
    s = run.settings
    s.validate()
    torch.set_num_threads(s.threads)
    if run.resume:
        state, rng = load_checkpoint(run.resume, s)
    else:
        state, rng = new_state(s), np.random.default_rng(s.seed)
    state.runs.append({'command': run.command, 'from_step': state.step, 'to_step': None,
                       'settings': s.to_dict()})
    sampler = CropSampler(run.train_images, s.augment)
    checkpoint = Path(run.out_dir) / CHECKPOINT_NAME
    started = datetime.datetime.now(datetime.timezone.utc).isoformat(timespec='seconds')
    interrupted = False
    try:
        train_steps(state, sampler, s, rng, s.steps,
                    on_checkpoint=lambda: save_checkpoint(checkpoint, state, s, rng),
                    progress=progress)
    except KeyboardInterrupt:
        interrupted = True
    state.runs[-1]['to_step'] = state.step
    save_checkpoint(checkpoint, state, s, rng)
    inference = DetectorSettings(
        nominal_input_width=round(s.inference_sigma * s.augment.reference_width),
        band_factor=s.band_factor)
    val = None
    if run.val_images and not interrupted:
        images = run.val_images
        if len(images) > s.val_max_images:  # evenly spaced over sequences, deterministic
            idx = np.linspace(0, len(images) - 1, s.val_max_images).round().astype(int)
            images = [images[i] for i in idx]
        # The score threshold written into the config is the one with the best validation F1.
        by_threshold = {}
        for threshold in s.thresholds:
            detector = WheelDetector(model=copy.deepcopy(state.ema),
                                     **(asdict(inference) | {'score_threshold': threshold}))
            by_threshold[threshold] = evaluate_detector(detector, images, s, progress=progress)
        best = max(by_threshold, key=lambda t: by_threshold[t]['f1'])
        inference.score_threshold = best
        val = by_threshold[best] | {'score_threshold': best,
                                    'f1_by_threshold': {str(t): r['f1']
                                                        for t, r in by_threshold.items()}}
        torch.set_num_threads(s.threads)
    n_wheels = sum(int(np.count_nonzero(im.visible >= s.augment.min_visible))
                   for im in run.train_images)
    record = {
        'command': run.command, 'data': run.sources,
        'train_images': len(run.train_images), 'train_wheels': n_wheels,
        'val_images': len(run.val_images), 'val_fraction': run.val_fraction,
        'val_groups': sorted({im.group for im in run.val_images})[:50],
        'seed': s.seed, 'steps_done': state.step, 'steps_planned': s.steps,
        'interrupted': interrupted, 'resumed_from': str(run.resume) if run.resume else None,
        'train_time_s': round(state.elapsed_s, 1), 'started': started,
        'finished': datetime.datetime.now(datetime.timezone.utc).isoformat(timespec='seconds'),
        'threads': s.threads, 'settings': s.to_dict(), 'runs': state.runs,
        'final_loss': state.history[-1] if state.history else None,
        'validation': val, 'git_commit': git_commit(Path(__file__).resolve().parents[2]),
        'torch': torch.__version__, 'python': platform.python_version(),
        'machine': platform.machine(),
    }
    write_model(run.out_dir, state, s, record, inference)
    if interrupted:
        raise KeyboardInterrupt
    return record
