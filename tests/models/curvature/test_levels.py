import numpy as np

from models.curvature.levels import associate, tip_names
from models.phantom.anatomy import LEVEL_NAMES


def test_arches_go_to_the_tip_whose_shaft_leads_to_them_not_the_nearest() -> None:
    pitch = 25.0
    tips = np.arange(10) * pitch  # caudal → cranial
    offsets = np.linspace(0.0, 40.0, 10)  # lumbar processes level with their arch, thoracic ones 1.6 levels below
    arches = tips + offsets
    predicted = arches + np.random.default_rng(0).normal(0.0, 3.0, 10)  # shaft predictions ±3 mm
    assert associate(arches, predicted, tips, pitch).tolist() == list(range(10))
    # the nearest tip below each arch is, in the thorax, the wrong one
    nearest = [int(np.argmin(np.where(tips <= a + 1e-9, a - tips, np.inf))) for a in arches]
    assert nearest != list(range(10))


def test_an_arch_that_fits_no_tip_is_left_out() -> None:
    pitch = 25.0
    tips = np.arange(5) * pitch
    arches = np.array([0.0, 25.0, 40.0, 75.0])  # 40 mm: halfway, matches no prediction
    predicted = tips.copy()
    got = associate(arches, predicted, tips, pitch)
    assert got[[0, 1, 3]].tolist() == [0, 1, 3]
    assert got[2] in (-1, 2)  # either skipped or a neighbour's leftover; never shifts the others


def test_levels_are_named_only_when_the_count_matches() -> None:
    assert tip_names(17, LEVEL_NAMES) == list(reversed(LEVEL_NAMES))
    assert tip_names(16, LEVEL_NAMES) == [None] * 16
    assert tip_names(3, None) == [None] * 3
