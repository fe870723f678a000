"""From network output to a detection: peak cell, sub-cell offset, confidence; and the training targets."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from models.detector.network import FRAME_BLOCK, OUTPUT_STRIDE

CELL_PX = FRAME_BLOCK * OUTPUT_STRIDE  # one output cell = 16 × 16 pixels of the 640 × 480 frame


@dataclass(frozen=True)
class Peak:
    """The strongest heatmap peak, in continuous 640 × 480 pixel coordinates (integers at pixel centres)."""

    confidence: float  # sigmoid of the peak logit, 0–1
    x_px: float
    y_px: float


def cell_of(col_px: float, row_px: float) -> tuple[int, int, float, float]:
    """Output cell (i row, j col) containing a frame point, and the point's offset (ox, oy) in [0, 1) in it."""
    u, v = (col_px + 0.5) / CELL_PX, (row_px + 0.5) / CELL_PX
    j, i = int(np.floor(u)), int(np.floor(v))
    return i, j, u - j, v - i


def decode(output: torch.Tensor) -> list[Peak]:
    """(B, 3, h, w) network output -> one peak per image: argmax cell plus its regressed offset."""
    b, _, _, w = output.shape
    flat = output[:, 0].reshape(b, -1)
    idx = torch.argmax(flat, dim=1)
    peaks = []
    for n in range(b):
        k = int(idx[n])
        i, j = divmod(k, w)
        ox, oy = float(output[n, 1, i, j]), float(output[n, 2, i, j])
        peaks.append(
            Peak(
                confidence=float(torch.sigmoid(flat[n, k])),
                x_px=(j + ox) * CELL_PX - 0.5,
                y_px=(i + oy) * CELL_PX - 0.5,
            )
        )
    return peaks


def heatmap_targets(
    visible: np.ndarray, col_px: np.ndarray, row_px: np.ndarray, hw: tuple[int, int], sigma_cells: float = 1.0
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
    """Gaussian heatmaps (B, h, w), offset targets (B, 2), peak cells (B, 2) long, and a (B,) positive mask."""
    h, w = hw
    n = len(visible)
    heat = np.zeros((n, h, w), dtype=np.float32)
    offsets = np.zeros((n, 2), dtype=np.float32)
    cells = np.zeros((n, 2), dtype=np.int64)
    ii, jj = np.mgrid[0:h, 0:w]
    for k in range(n):
        if not visible[k]:
            continue
        i, j, ox, oy = cell_of(float(col_px[k]), float(row_px[k]))
        i, j = min(max(i, 0), h - 1), min(max(j, 0), w - 1)
        cy, cx = i + oy - 0.5, j + ox - 0.5  # the point in cell-centre coordinates
        g = np.exp(-((ii - cy) ** 2 + (jj - cx) ** 2) / (2 * sigma_cells**2))
        g[i, j] = 1.0
        heat[k] = g
        offsets[k] = (ox, oy)
        cells[k] = (i, j)
    return torch.from_numpy(heat), torch.from_numpy(offsets), torch.from_numpy(cells), torch.from_numpy(visible.copy())
