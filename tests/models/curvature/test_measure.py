"""The steps of measure_curvature that tie tips, arches and laminae together."""

import numpy as np

from models.curvature.measure import _assign_leftovers, _behind_laminae, _in_consecutive_run
from models.curvature.spinous import Tips
from models.curvature.vertebrae import LaminaDepth, VertebraTilt


def _tips(y: list[float], z: list[float]) -> Tips:
    xy = np.column_stack([np.zeros(len(y)), y])
    return Tips(xy, np.array(z), np.zeros(len(y)), np.full((len(y), 2), np.nan))


def test_a_crest_at_the_laminae_below_the_last_process_is_not_a_process() -> None:
    y = np.linspace(-60.0, 120.0, 361)
    lamina = LaminaDepth(y, np.full_like(y, -45.0), np.ones_like(y, dtype=bool))
    # the sacrum's crest 1 mm behind the laminae, then L5, L4, L3 standing 20 mm behind them
    tips, dropped = _behind_laminae(_tips([-28.0, 1.0, 29.0, 50.0], [-44.0, -25.0, -24.0, -25.0]), lamina, 8.0, 25.0)
    assert dropped == 1
    np.testing.assert_allclose(tips.xy_mm[:, 1], [1.0, 29.0, 50.0])
    assert np.isfinite(tips.tilt_deg).all()


def test_a_low_crest_higher_up_is_kept_and_unseen_laminae_drop_nothing() -> None:
    y = np.linspace(-60.0, 120.0, 361)
    seen = LaminaDepth(y, np.full_like(y, -45.0), np.ones_like(y, dtype=bool))
    # a rotated vertebra's tip in the laminae's band reads as their depth: not at the caudal end, so it stays
    tips, dropped = _behind_laminae(_tips([1.0, 29.0, 50.0], [-25.0, -42.0, -25.0]), seen, 8.0, 25.0)
    assert dropped == 0 and len(tips) == 3
    unseen = LaminaDepth(y, np.full_like(y, -45.0), np.zeros_like(y, dtype=bool))
    assert _behind_laminae(_tips([-28.0, 1.0], [-44.0, -25.0]), unseen, 8.0, 25.0)[1] == 0


def _arch(y: float) -> VertebraTilt:
    return VertebraTilt(0.0, y, 0.0, 0.9, "arch")


def test_a_left_out_arch_takes_a_tip_only_between_its_neighbours_tips() -> None:
    measured = [_arch(y) for y in (0.0, 30.0, 60.0, 95.0)]
    tip_of = [0, 1, -1, 4]
    predicted = np.array([0.0, 30.0, 58.0, 62.0, 95.0])  # tip 3's prediction is nearest, tip 2's is in order too
    _assign_leftovers(measured, tip_of, [0, 1, 2, 3], predicted, 25.0)
    assert tip_of == [0, 1, 2, 4] or tip_of == [0, 1, 3, 4]
    measured = [_arch(y) for y in (0.0, 30.0, 60.0, 95.0)]
    tip_of = [0, 2, -1, 3]  # the neighbours leave no tip between them: none is taken out of order
    _assign_leftovers(measured, tip_of, [0, 1, 2, 3], np.array([0.0, 20.0, 30.0, 95.0, 120.0]), 25.0)
    assert tip_of == [0, 2, -1, 3]


def test_a_tip_is_sure_when_it_continues_a_run_of_consecutive_pairs() -> None:
    rows = [0, 1, 2, 3, 4, 5]
    tip_of = [0, 1, 2, 4, 5, -1]  # arch 2 → tip 2 then a level missed: arch 3 → tip 4
    sure = _in_consecutive_run(tip_of, rows)
    assert sure == {0, 1, 4}  # 2 and 3: a tip skipped between them; 4: the arch above has none, the one below agrees
