"""Naming the levels from the anatomy: the last rib-bearing vertebra (T12) and the sacrum anchor the count.

Counting spinous processes from where the sweep began names the levels only when exactly the planned number of
processes was found (:func:`models.curvature.levels.tip_names`). A clinician counts from landmarks instead: the
sacrum (the first mobile process above it is L5) and the twelfth rib (its vertebra is T12). Each landmark found
gives every tip its name by counting from it; both found, they must agree (T12 is the sixth process above the
sacrum, L5…L1 between them), else the names follow the rib and the naming says by how many levels the sacrum's
count differs (a transitional lumbosacral vertebra, six lumbar vertebrae, or a missed process; a radiograph
decides). Without a landmark, the planned-count rule stands.

``LevelAnchors`` are positions along the patient's cranial axis (y, mm, the frame of the tips):

- ``sacrum_top_y_mm``: the cranial end of the sacrum's median crest (the top of S1);
- ``last_rib_y_mm``: the head of the lowest rib, at its costovertebral joint (the level of T12's body).

A thoracic spinous tip lies below its own vertebra (up to ~2 levels in the mid-thorax, less at T12, whose process
is inclined ~15°): T12's tip is taken as the nearest tip at or below the rib head, within one pitch.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from models.phantom.anatomy import LEVEL_NAMES

T12_INDEX = LEVEL_NAMES.index("T12")
L5_INDEX = LEVEL_NAMES.index("L5")


@dataclass(frozen=True)
class LevelAnchors:
    sacrum_top_y_mm: float | None = None
    last_rib_y_mm: float | None = None

    @property
    def any(self) -> bool:
        return self.sacrum_top_y_mm is not None or self.last_rib_y_mm is not None


@dataclass(frozen=True)
class LevelNaming:
    names: tuple[str | None, ...]  # per tip, caudal → cranial
    method: str  # "sacrum+rib", "rib", "sacrum", "count" or "none"
    note: str | None = None

    @property
    def identified(self) -> bool:
        return any(n is not None for n in self.names)


def _from_anchor(n_tips: int, anchor_tip: int, anchor_level: int) -> tuple[str | None, ...]:
    """Names of all tips when tip ``anchor_tip`` is level ``anchor_level`` (index into LEVEL_NAMES, cranial first);
    tips beyond T1 or L5 stay unnamed."""
    names: list[str | None] = []
    for k in range(n_tips):
        index = anchor_level - (k - anchor_tip)  # one tip cranial = one level up
        names.append(LEVEL_NAMES[index] if 0 <= index < len(LEVEL_NAMES) else None)
    return tuple(names)


def l5_tip(tip_y_mm: np.ndarray, sacrum_top_y_mm: float) -> int | None:
    """The first tip cranial of the sacrum's top: L5."""
    above = np.flatnonzero(tip_y_mm > sacrum_top_y_mm)
    return int(above[0]) if above.size else None


def t12_tip(tip_y_mm: np.ndarray, last_rib_y_mm: float, pitch_mm: float) -> int | None:
    """The tip nearest the rib head from below, within one pitch: T12."""
    below = np.flatnonzero((tip_y_mm <= last_rib_y_mm + 0.25 * pitch_mm) & (tip_y_mm >= last_rib_y_mm - pitch_mm))
    if not below.size:
        return None
    return int(below[np.argmin(np.abs(tip_y_mm[below] - last_rib_y_mm))])


def name_levels(
    tip_y_mm: Sequence[float] | np.ndarray,
    anchors: LevelAnchors,
    planned: Sequence[str] | None = LEVEL_NAMES,
) -> LevelNaming:
    """Names of the tips (caudal → cranial) from the anchors, or from the planned count when there is none."""
    y = np.asarray(tip_y_mm, dtype=float)
    n = len(y)
    pitch = float(np.median(np.diff(y))) if n >= 2 else 25.0
    from_sacrum = from_rib = None
    if anchors.sacrum_top_y_mm is not None:
        k = l5_tip(y, anchors.sacrum_top_y_mm)
        from_sacrum = None if k is None else _from_anchor(n, k, L5_INDEX)
    if anchors.last_rib_y_mm is not None:
        k = t12_tip(y, anchors.last_rib_y_mm, pitch)
        from_rib = None if k is None else _from_anchor(n, k, T12_INDEX)
    if from_rib is not None and from_sacrum is not None:
        if from_rib == from_sacrum:
            return LevelNaming(from_rib, "sacrum+rib")
        shift = from_sacrum.index("T12") - from_rib.index("T12") if "T12" in from_sacrum else None
        note = (
            "the count from the sacrum disagrees with the last rib"
            + (f" by {abs(shift)} level(s)" if shift is not None else "")
            + "; levels follow the rib (T12): a transitional vertebra or a missed process, confirm on a radiograph"
        )
        return LevelNaming(from_rib, "rib", note)
    if from_rib is not None:
        return LevelNaming(from_rib, "rib")
    if from_sacrum is not None:
        return LevelNaming(from_sacrum, "sacrum")
    if planned is not None and n == len(planned):
        return LevelNaming(tuple(reversed(list(planned))), "count")
    return LevelNaming((None,) * n, "none")
