"""Level names from the anatomy: the sacrum and the last rib anchor the count; agreement, disagreement, fallback."""

from __future__ import annotations

import numpy as np

from models.curvature.anchors import LevelAnchors, name_levels
from models.phantom.anatomy import LEVEL_NAMES

PITCH = 25.0


def _tips(first: str, last: str) -> tuple[np.ndarray, list[str]]:
    """Tips caudal → cranial from ``last`` (caudal) up to ``first``, one pitch apart; y of L5's tip is 0."""
    names = list(LEVEL_NAMES[LEVEL_NAMES.index(first) : LEVEL_NAMES.index(last) + 1])[::-1]
    y = np.array([PITCH * (LEVEL_NAMES.index("L5") - LEVEL_NAMES.index(n)) for n in names])
    return y, names


def test_both_anchors_name_a_partial_sweep_that_counting_cannot() -> None:
    y, truth = _tips("T4", "L5")  # the sweep missed T1–T3: 14 tips for 17 planned levels
    anchors = LevelAnchors(sacrum_top_y_mm=-15.0, last_rib_y_mm=5 * PITCH + 4.0)
    naming = name_levels(y, anchors)
    assert naming.method == "sacrum+rib" and list(naming.names) == truth
    assert name_levels(y, LevelAnchors()).method == "none"  # counting alone gives up


def test_the_rib_alone_names_a_sweep_that_missed_the_sacrum_and_one_lumbar_process() -> None:
    y, truth = _tips("T1", "L5")
    keep = [i for i, n in enumerate(truth) if n not in ("L5", "L3")]  # L5 not reached, L3 not detected
    naming = name_levels(y[keep], LevelAnchors(last_rib_y_mm=5 * PITCH + 3.0))
    assert naming.method == "rib"
    named = dict(zip([truth[i] for i in keep], naming.names, strict=True))
    assert all(named[n] == n for n in ("T12", "T11", "T1"))  # every level above the rib is right


def test_anchors_that_disagree_follow_the_rib_and_say_so() -> None:
    y, truth = _tips("T1", "L5")
    six_lumbar = np.concatenate([[-PITCH], y])  # an extra mobile process above the sacrum (a lumbarised S1)
    naming = name_levels(six_lumbar, LevelAnchors(sacrum_top_y_mm=-PITCH - 15.0, last_rib_y_mm=5 * PITCH + 4.0))
    assert naming.method == "rib" and naming.note is not None and "1 level" in naming.note
    assert list(naming.names[1:]) == truth and naming.names[0] is None


def test_without_anchors_the_planned_count_still_names_a_complete_sweep() -> None:
    y, truth = _tips("T1", "L5")
    naming = name_levels(y, LevelAnchors())
    assert naming.method == "count" and list(naming.names) == truth
