"""Training the heatmap network on simulated frames (CPU, seeded).

Loss: the penalty-reduced focal loss of CenterNet on the heatmap (Gaussian targets, σ = 1 cell = 2 mm) plus
an L1 loss on the sub-cell offset at the true cell. Augmentation per batch: left–right flip (labels mirrored),
gain/offset/gamma jitter and a little additive noise. AdamW with a one-cycle learning-rate schedule. The
decision threshold is chosen on validation phantoms (their own seed stream) as the lowest confidence whose
false-detection rate between vertebrae is ≤ 2 %, kept within [0.2, 0.9]. ``init`` starts from trained
weights (fine-tuning, e.g. v2 from v1) instead of a fresh initialisation; the architecture must match.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import torch
from torch.nn import functional as fn

from models.detector.data import FrameSet
from models.detector.decode import heatmap_targets
from models.detector.detector import SpinousProcessDetector
from models.detector.evaluate import EvalResult, run_detector, score
from models.detector.network import NetConfig, SpinousNet, normalise_small


@dataclass(frozen=True)
class TrainConfig:
    seed: int = 0
    epochs: int = 8
    batch_size: int = 32
    lr: float = 3e-3
    weight_decay: float = 1e-4
    offset_weight: float = 1.0
    threads: int = 2
    net: NetConfig = field(default_factory=NetConfig)


@dataclass(frozen=True)
class TrainResult:
    net: SpinousNet
    threshold: float
    epoch_losses: list[float]
    first_batch_loss: float
    seconds: float
    val: EvalResult | None


def detection_loss(
    out: torch.Tensor,
    heat: torch.Tensor,
    offsets: torch.Tensor,
    cells: torch.Tensor,
    pos: torch.Tensor,
    offset_weight: float = 1.0,
) -> torch.Tensor:
    """Focal heatmap loss (normalised by the number of positives) + offset L1 at the true cells."""
    logit = out[:, 0]
    log_p, log_not_p = fn.logsigmoid(logit), fn.logsigmoid(-logit)
    p = torch.exp(log_p)
    is_peak = heat >= 1.0
    pos_term = -(log_p * (1 - p) ** 2)[is_peak].sum()
    neg_term = -(log_not_p * p**2 * (1 - heat) ** 4)[~is_peak].sum()
    n_pos = max(int(pos.sum()), 1)
    loss = (pos_term + neg_term) / n_pos
    if bool(pos.any()):
        idx = torch.nonzero(pos).squeeze(1)
        pred = out[idx, 1:, cells[idx, 0], cells[idx, 1]]
        loss = loss + offset_weight * fn.l1_loss(pred, offsets[idx])
    return loss


def augment(x: torch.Tensor, col_px: np.ndarray, rng: np.random.Generator) -> tuple[torch.Tensor, np.ndarray]:
    """Jitter a batch of (B, 1, 120, 160) images in 0–255; returns the images and mirrored labels."""
    b = x.shape[0]
    flip = rng.random(b) < 0.5
    x = x.clone()
    if flip.any():
        idx = torch.from_numpy(np.flatnonzero(flip))
        x[idx] = torch.flip(x[idx], dims=[3])
    cols = np.where(flip, 639.0 - col_px, col_px)
    gain = torch.from_numpy(rng.uniform(0.75, 1.25, size=(b, 1, 1, 1)).astype(np.float32))
    offset = torch.from_numpy(rng.uniform(-20.0, 20.0, size=(b, 1, 1, 1)).astype(np.float32))
    gamma = torch.from_numpy(rng.uniform(0.8, 1.25, size=(b, 1, 1, 1)).astype(np.float32))
    x = 255.0 * (x / 255.0).clamp(0, 1) ** gamma
    x = x * gain + offset + torch.from_numpy(rng.normal(0.0, 3.0, size=x.shape).astype(np.float32))
    return x.clamp(0.0, 255.0), cols


def pick_threshold(frames: FrameSet, confidences: np.ndarray, max_false_rate: float = 0.02) -> float:
    """Lowest threshold in [0.2, 0.9] with at most ``max_false_rate`` detections between vertebrae."""
    between = np.isnan(frames.col_px)
    for t in np.arange(0.2, 0.905, 0.01):
        if between.sum() == 0 or np.mean(confidences[between] >= t) <= max_false_rate:
            return float(round(t, 2))
    return 0.9


def train(
    config: TrainConfig,
    train_frames: FrameSet,
    val_frames: FrameSet | None = None,
    progress: Callable[[int, float], None] | None = None,
    init: SpinousNet | None = None,
) -> TrainResult:
    """Train a network on ``train_frames`` (fresh, or a copy of ``init``); ``progress(samples_done, loss)`` is
    called per batch."""
    torch.manual_seed(config.seed)
    torch.set_num_threads(config.threads)
    rng = np.random.default_rng(config.seed)
    net = SpinousNet(config.net)
    if init is not None:
        net.load_state_dict(init.state_dict())  # raises on an architecture mismatch, naming the tensors
    opt = torch.optim.AdamW(net.parameters(), lr=config.lr, weight_decay=config.weight_decay)
    n = len(train_frames)
    steps_per_epoch = max(n // config.batch_size, 1)
    sched = torch.optim.lr_scheduler.OneCycleLR(
        opt, max_lr=config.lr, total_steps=config.epochs * steps_per_epoch, pct_start=0.15
    )
    images = torch.from_numpy(train_frames.images)
    started = time.perf_counter()
    epoch_losses: list[float] = []
    first = float("nan")
    for _ in range(config.epochs):
        net.train()
        order = rng.permutation(n)
        total = 0.0
        for s in range(steps_per_epoch):
            idx = order[s * config.batch_size : (s + 1) * config.batch_size]
            x, cols = augment(images[idx].to(torch.float32).unsqueeze(1), train_frames.col_px[idx], rng)
            heat, offsets, cells, pos = heatmap_targets(
                train_frames.visible[idx], cols, train_frames.row_px[idx], (30, 40)
            )
            loss = detection_loss(net(normalise_small(x)), heat, offsets, cells, pos, config.offset_weight)
            opt.zero_grad()
            loss.backward()
            opt.step()
            sched.step()
            value = float(loss.detach())
            if first != first:  # nan: the first batch
                first = value
            total += value
            if progress is not None:
                progress(len(idx), value)
        epoch_losses.append(total / steps_per_epoch)
    net.eval()
    threshold, val = 0.5, None
    if val_frames is not None:
        detector = SpinousProcessDetector(net, threshold=0.0)
        confidences = _confidences(detector, val_frames)
        threshold = pick_threshold(val_frames, confidences)
        detector.threshold = threshold
        present, x_px = run_detector(detector, val_frames)
        val = score(val_frames, present, x_px)
    return TrainResult(net, threshold, epoch_losses, first, time.perf_counter() - started, val)


def _confidences(detector: SpinousProcessDetector, frames: FrameSet) -> np.ndarray:
    out = []
    for start in range(0, len(frames), 64):
        x = torch.from_numpy(frames.images[start : start + 64]).to(torch.float32).unsqueeze(1)
        out += [d.confidence for d in detector.detect_small(normalise_small(x))]
    return np.array(out)
