"""Which vertebral tilts to trust: a second look at the ones that disagree with their neighbours.

A tilt more than ``outlier_deg`` off the value its two nearest neighbours interpolate is measured again in a narrow
range around that value (``second_look``), and the second look replaces the first only if its axis mirrors the
bone better (a higher symmetry score): the neighbours choose where to look again, the image decides. Tilts whose
symmetry is below ``min_score`` are not trusted at all.

The neighbours' value cannot decide by itself, because an end vertebra is where the tilt turns back: it is off the
line through its neighbours by construction, and where neighbours are missing the interpolation spans the levels
the curve turns in. On population seed 2026, phantom 1 (T9–L3, 63.7°), the L3 end vertebra's tilt, measured at
symmetry 0.93, stood 13° off its neighbours' value (the arch above it was not trusted, so both nearest lay below);
a rule that kept the second look whatever it mirrored replaced it by a 0.83 one 7° lower, and the curve read 56.5°.
Kept, the first look gives 63.2°. On phantom 0 the same rule dropped the cranial-most arch (T2, 0.62; its second
look 0.59) and with it the only measured end of the compensatory curve above the main one.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from models.curvature.vertebrae import VertebraTilt

SecondLook = Callable[[VertebraTilt, float], VertebraTilt]  # (first look, the neighbours' tilt [deg]) -> second


def neighbours_tilt_deg(y_mm: np.ndarray, tilt_deg: np.ndarray, pos: int) -> float:
    """The tilt [deg] that the two measurements nearest to ``pos`` (along y) give at its y: interpolated between
    them, or the nearer one's where both lie on one side."""
    others = np.delete(np.arange(len(y_mm)), pos)
    near = others[np.argsort(np.abs(y_mm[others] - y_mm[pos]))[:2]]
    order = np.argsort(y_mm[near])
    return float(np.interp(y_mm[pos], y_mm[near][order], tilt_deg[near][order]))


def clean_tilts(
    measured: list[VertebraTilt], second_look: SecondLook, *, min_score: float, outlier_deg: float, rounds: int = 2
) -> list[int]:
    """Indices of the trusted measurements (caudal → cranial order kept); ``measured`` is updated in place where a
    second look mirrored better (see the module docstring)."""
    keep = [i for i, m in enumerate(measured) if m.score >= min_score]
    for _ in range(rounds):
        if len(keep) < 3:
            break
        tilts = np.array([measured[i].tilt_deg for i in keep])
        ys = np.array([measured[i].y_mm for i in keep])
        changed = False
        for pos, i in enumerate(keep):
            expected = neighbours_tilt_deg(ys, tilts, pos)
            if abs(tilts[pos] - expected) > outlier_deg:
                redo = second_look(measured[i], expected)
                if redo.score > measured[i].score:
                    measured[i] = redo
                    changed = True
        if not changed:
            break
    return keep
