import numpy as np

from models.curvature.curves import find_curves, turning_points

# The true endplate tilts, L5 → T1, of the right thoracic 30° phantom (T5–T12): -15° at T12, +15° at T5.
TILTS = np.array([0, -1.6, -5.8, -10.5, -13.9, -15, -13, -7.9, -1.4, 5.1, 10.4, 13.8, 15, 12.5, 7, 1.9, 0])


def test_curves_run_between_the_alternating_extremes() -> None:
    t = TILTS
    assert turning_points(t, 5.0) == [0, 5, 12, 16]
    spans = find_curves(t, 5.0)
    assert [(s.lower, s.upper, round(s.angle_deg, 1), s.convex) for s in spans] == [
        (0, 5, -15.0, "left"),
        (5, 12, 30.0, "right"),
        (12, 16, -15.0, "left"),
    ]


def test_wiggles_smaller_than_the_threshold_do_not_split_a_curve() -> None:
    rng = np.random.default_rng(0)
    noisy = TILTS + rng.uniform(-1.5, 1.5, TILTS.size)
    spans = find_curves(noisy, 5.0)
    assert len(spans) == 3 and spans[1].angle_deg > 25.0


def test_a_straight_spine_has_no_curve() -> None:
    assert find_curves(np.array([0.5, -0.8, 1.0, 0.2, -1.1]), 5.0) == []
    assert turning_points(np.array([3.0]), 5.0) == []
