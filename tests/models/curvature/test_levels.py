import numpy as np

from models.curvature.levels import associate, predicted_arch_y, tip_names
from models.curvature.spinous import Tips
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


def test_a_missed_arch_does_not_move_the_arches_above_it_onto_their_neighbours_tips() -> None:
    """The shafts' predictions run 10 mm long over the upper thorax (as they do on the hard world's scans) and the
    arch of tip 11 is not seen: the arches' own spacing says one level is missing there, so the arches above keep
    their own tips instead of each taking the one below."""
    tips = np.cumsum(np.r_[0.0, np.full(16, 24.0)])  # 17 tips, caudal → cranial
    offsets = np.r_[np.zeros(5), np.linspace(16.0, 36.0, 5), np.linspace(35.0, 14.0, 7)]
    spacing_shrinks = np.r_[np.zeros(10), -np.arange(1, 8) * 1.5]  # upper thoracic vertebrae are shorter
    arches_all = tips + offsets + spacing_shrinks
    predicted = arches_all + np.r_[np.zeros(10), np.full(7, 10.0)]
    seen = np.r_[np.arange(11), np.arange(12, 17)]  # arch 11 missed
    got = associate(arches_all[seen], predicted, tips, 24.0)
    assert got.tolist() == seen.tolist()


def test_the_offset_of_untraced_thoracic_processes_is_interpolated_not_taken_for_lumbar() -> None:
    pitch = 25.0
    y_tips = np.arange(8) * pitch
    shaft = np.full((8, 2), np.nan)
    # processes 3, 4 and 7 show a shaft falling 1 mm per mm from 10 mm above the laminae: 10 mm to their arch
    for k in (3, 4, 7):
        shaft[k] = (10.0 + y_tips[k], -1.0)
    tips = Tips(np.column_stack([np.zeros(8), y_tips]), np.full(8, 10.0), np.zeros(8), shaft)
    y = np.linspace(-50.0, 300.0, 701)
    predicted = predicted_arch_y(tips, y, np.zeros_like(y), pitch)
    offset = predicted - y_tips
    np.testing.assert_allclose(offset[[3, 4, 5, 6, 7]], 10.0, atol=0.6)  # 5 and 6: between traced ones
    assert offset[0] == offset[1] == 0.0  # caudal of every shaft: lumbar, level with the arch
    assert 0.0 < offset[2] < offset[3]
