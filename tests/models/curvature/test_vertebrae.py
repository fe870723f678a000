import numpy as np
import pytest

from models.curvature.vertebrae import BoneMap, SymmetryTilt, VertebraConfig


def _vertebra_map(tilt_deg: float, centre: tuple[float, float], clip_right_mm: float | None = None) -> BoneMap:
    """A symmetric 'vertebra' (two transverse bars, two laminae, a spinous blob) tilted by ``tilt_deg``."""
    s = 1.0
    xs = np.arange(-80.0, 80.0, s)
    ys = np.arange(-60.0, 60.0, s)
    X, Y = np.meshgrid(xs, ys)
    a = np.radians(tilt_deg)
    u = (X - centre[0]) * np.cos(a) + (Y - centre[1]) * np.sin(a)  # across the vertebra
    v = -(X - centre[0]) * np.sin(a) + (Y - centre[1]) * np.cos(a)  # along its axis
    shape = ((np.abs(u) - 28.0) / 10.0) ** 2 + (v / 4.0) ** 2 < 1.0  # transverse processes
    shape |= ((np.abs(u) - 10.0) / 5.0) ** 2 + ((v - 2.0) / 7.0) ** 2 < 1.0  # laminae
    shape |= (u / 3.5) ** 2 + ((v + 6.0) / 5.0) ** 2 < 1.0  # spinous process, caudal
    value = shape.astype(float)
    support = np.ones_like(value)
    if clip_right_mm is not None:
        support[:, xs > clip_right_mm] = 0.0
        value[:, xs > clip_right_mm] = 0.0
    return BoneMap(value, support, (float(xs[0]), float(ys[0])), s)


@pytest.mark.parametrize("tilt", [-22.0, -7.5, 0.0, 4.0, 13.0])
def test_the_mirror_axis_gives_the_tilt(tilt: float) -> None:
    bones = _vertebra_map(tilt, (3.0, -2.0))
    # the search starts from the spinous line's tilt, typically smaller than the vertebra's (axial rotation)
    measured = SymmetryTilt(bones, VertebraConfig()).measure(0.0, 0.0, guess_deg=0.6 * tilt, source="arch")
    assert measured.tilt_deg == pytest.approx(tilt, abs=0.5)
    assert measured.score > 0.9


def test_a_window_cut_off_on_one_side_is_compared_only_where_both_halves_were_imaged() -> None:
    bones = _vertebra_map(9.0, (0.0, 0.0), clip_right_mm=30.0)  # the right transverse process partly outside
    measured = SymmetryTilt(bones, VertebraConfig()).measure(0.0, 0.0, guess_deg=2.0, source="arch")
    assert measured.tilt_deg == pytest.approx(9.0, abs=1.0)
