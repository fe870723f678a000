"""``ProbeCalibration.T_probe_image_mm``: the ImageToProbe matrix Slicer gets agrees with the pixel map."""

from __future__ import annotations

import numpy as np
import pytest

from controller.sensing.calibration import ProbeCalibration


@pytest.mark.parametrize("lateral_sign", [1, -1])
def test_image_to_probe_matrix_is_the_pixel_map_and_right_handed(lateral_sign: int) -> None:
    calibration = ProbeCalibration(
        "r1", "p1", width_px=300, height_px=200, spacing_lateral_mm=0.2, spacing_axial_mm=0.3,
        origin_col=140.0, origin_row=-2.0, lateral_sign=lateral_sign,  # type: ignore[arg-type]
    )  # fmt: skip
    T = calibration.T_probe_image_mm()
    rng = np.random.default_rng(5)
    cols, rows = rng.uniform(0, 299, 20), rng.uniform(0, 199, 20)
    x_mm, z_mm = calibration.pixel_to_probe_mm(cols, rows)
    mapped = T @ np.vstack([cols, rows, np.zeros(20), np.ones(20)])
    np.testing.assert_allclose(mapped[0], x_mm, atol=1e-9)
    np.testing.assert_allclose(mapped[1], 0.0, atol=1e-12)  # the image plane is the probe's x–z plane
    np.testing.assert_allclose(mapped[2], z_mm, atol=1e-9)
    assert np.linalg.det(T[:3, :3]) > 0
