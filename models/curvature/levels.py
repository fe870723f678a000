"""Which spinous-process tip belongs to which posterior arch, and which vertebral level each one is.

**Arch ↔ tip.** A spinous process leaves its arch and points caudally, steeply in the thorax: its tip lies up to
two levels below its own arch, so the nearest tip is often the wrong one, and positions alone cannot tell a tip
from its neighbour (shifting every pair by one level fits just as well). The process itself can: the detections
trace its shaft from the tip cranially and down towards the laminae (:attr:`Tips.shaft`); following that line to
the depth of the laminae predicts where the tip's own arch is. Arches and tips are then matched monotonically
(dynamic programming) to the predictions, within the anatomical range of offsets (tip from half a level above to
2.2 levels below its arch), skipping between two arches as many tips as the arches' own spacing says levels lie
between them; arches that fit nowhere are left unassigned. The spacing term matters because the predictions
run long by up to half a level over the upper thorax (the visible part of the shaft is flatter than the process
is on its way down), and a missed arch would otherwise move every arch above it onto its neighbour's tip.

**Levels.** Level names come from counting spinous processes, the way a clinician counts them by palpation: if
the number of tips found equals the number of levels the scan was planned to cover (``levels``, cranial first,
e.g. T1–L5), tip *k* from the caudal end is the *k*-th level from the caudal end. Otherwise levels are not
identified (``None``): a missed or extra process would shift every name.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from models.curvature.spinous import Tips

SKIP_COST = 1.0  # leaving an arch without a tip costs as much as a pitch of misfit
GAP_COST = 1.0  # per level of disagreement between the arches' spacing and the tips skipped between them


def predicted_arch_y(tips: Tips, y_mm: np.ndarray, lamina_z_mm: np.ndarray, pitch_mm: float) -> np.ndarray:
    """Where each tip's own arch should be: follow the process's shaft (``tips.shaft``) cranially from the tip until
    it reaches the depth of the laminae (``lamina_z_mm`` at ``y_mm``). A tip without a traced shaft cranial of one
    with a shaft gets the offset interpolated along the spine between the traced ones around it (or the nearest
    traced one's above the last); caudal of every traced shaft (lumbar processes point straight back) a tip is
    level with its arch. The offset changes slowly from level to level, so two or three untraced processes in a
    row in the thorax are not lumbar ones."""
    n = len(tips)
    offset = np.full(n, np.nan)
    for k, ((a, b), y_tip) in enumerate(zip(tips.shaft, tips.xy_mm[:, 1], strict=True)):
        if not np.isfinite(b):
            continue
        ys = np.arange(y_tip, y_tip + 2.2 * pitch_mm, 0.5)
        gap = a + b * ys - np.interp(ys, y_mm, lamina_z_mm)  # shaft above the laminae while > 0
        below = np.flatnonzero(gap <= 0.0)
        offset[k] = (ys[below[0]] if below.size else ys[int(np.argmin(gap))]) - y_tip
    traced = np.flatnonzero(np.isfinite(offset))
    if traced.size == 0:
        return tips.xy_mm[:, 1].copy()
    y_tips = tips.xy_mm[:, 1]
    untraced = ~np.isfinite(offset)
    offset[untraced] = np.interp(y_tips[untraced], y_tips[traced], offset[traced])
    lumbar = np.arange(n) < traced[0]
    # the lowest traced process's offset falls to zero over the one below it (L1's process is short and flat)
    offset[lumbar] = 0.0
    if traced[0] > 0:
        offset[traced[0] - 1] = 0.5 * offset[traced[0]]
    return y_tips + offset


def local_arch_pitch_mm(arch_y_mm: np.ndarray, pitch_mm: float, window: int = 2) -> np.ndarray:
    """The spacing of one level at each gap between neighbouring arches (``len - 1``): the median of the spacings
    around it (``window`` on each side, itself excluded) that are not themselves a missed arch's double gap.
    Vertebrae are shorter in the upper thorax than in the lumbar spine, so one pitch for the whole spine would
    take a two-level gap there for one and a half."""
    spacing = np.diff(arch_y_mm)
    single = spacing[spacing < 1.5 * pitch_mm]
    default = float(np.median(single)) if single.size else pitch_mm
    local = np.full(spacing.size, default)
    for i in range(spacing.size):
        around = np.concatenate([spacing[max(0, i - window) : i], spacing[i + 1 : i + 1 + window]])
        around = around[around < 1.5 * default]
        if around.size:
            local[i] = float(np.median(around))
    return local


def associate(arch_y_mm: np.ndarray, predicted_mm: np.ndarray, tip_y_mm: np.ndarray, pitch_mm: float) -> np.ndarray:
    """For each arch (caudal → cranial), the index of its tip (caudal → cranial) or -1: the monotone assignment
    that best matches every arch with a tip whose shaft leads to it (``predicted_mm``), within the anatomical range
    of arch–tip offsets, and that skips as many tips between two arches as the arches' own spacing says levels
    lie between them. The second term does not depend on the shafts: a prediction that runs long over the whole
    thorax (it does where the shaft bends on its way to the laminae) would otherwise move every arch above a
    missed one onto its neighbour's tip."""
    m, n = len(arch_y_mm), len(tip_y_mm)
    result = np.full(m, -1, dtype=int)
    if m == 0 or n == 0 or pitch_mm <= 0:
        return result
    offset = (arch_y_mm[:, None] - tip_y_mm[None, :]) / pitch_mm
    misfit = np.abs(arch_y_mm[:, None] - predicted_mm[None, :]) / pitch_mm
    misfit[(offset < -0.5) | (offset > 2.2)] = np.inf
    # levels from the first arch to each one, at the local pitch: levels between j' and j = cum[j] − cum[j']
    cum_levels = np.concatenate([[0.0], np.cumsum(np.diff(arch_y_mm) / local_arch_pitch_mm(arch_y_mm, pitch_mm))])
    cost = np.full((m, n), np.inf)
    back = np.full((m, n, 2), -1, dtype=int)
    for j in range(m):
        for k in range(n):
            if not np.isfinite(misfit[j, k]):
                continue
            best, arg = j * SKIP_COST, (-1, -1)  # every arch before j left without a tip
            for jp in range(j):
                levels_between = cum_levels[j] - cum_levels[jp]
                for kp in range(k):
                    c = cost[jp, kp] + (j - jp - 1) * SKIP_COST + GAP_COST * abs(levels_between - (k - kp))
                    if c < best:
                        best, arg = c, (jp, kp)
            cost[j, k] = best + misfit[j, k]
            back[j, k] = arg
    total = cost + (m - 1 - np.arange(m))[:, None] * SKIP_COST
    if not np.isfinite(total).any() or np.min(total) >= m * SKIP_COST:
        return result
    jk = np.unravel_index(int(np.argmin(total)), total.shape)
    j, k = int(jk[0]), int(jk[1])
    while j >= 0:
        result[j] = k
        j, k = int(back[j, k, 0]), int(back[j, k, 1])
    return result


def tip_names(n_tips: int, levels: Sequence[str] | None) -> list[str | None]:
    """Names of the tips (caudal → cranial) when their count matches the planned ``levels`` (cranial first)."""
    if levels is None or n_tips != len(levels):
        return [None] * n_tips
    return list(reversed(list(levels)))
