"""Clicks on a depth image → points on the back → a scan region; each bad mark refused, naming which one."""

from __future__ import annotations

import numpy as np
import pytest

from controller.sensing.marks import DepthSnapshot, MarkRefused, point_of_click, region_from_marks
from controller.sensing.surface import CameraIntrinsics

K = CameraIntrinsics(64, 48, 40.0, 40.0, 31.5, 23.5)
DEPTH_M = 0.8


def looking_down(height_m: float = 1.0) -> np.ndarray:
    """A camera ``height_m`` above the robot's origin looking straight down (image right = world −y, down = −x)."""
    T = np.eye(4)
    T[:3, 0], T[:3, 1], T[:3, 2] = (0.0, -1.0, 0.0), (-1.0, 0.0, 0.0), (0.0, 0.0, -1.0)
    T[:3, 3] = (0.0, 0.0, height_m)
    return T


def flat_snapshot() -> DepthSnapshot:
    """A flat table 0.8 m below the camera, with a hole (no depth) in its top-left corner."""
    depth = np.full((K.height_px, K.width_px), DEPTH_M, dtype=np.float32)
    depth[:10, :10] = np.nan
    return DepthSnapshot(depth, K, looking_down(), "test")


def test_a_click_is_deprojected_through_the_intrinsics_and_the_extrinsic() -> None:
    p = np.array(point_of_click(flat_snapshot(), (51.5, 3.5), "start_px"))
    # optical (x, y, z) = ((52 - 31.5)·0.8/40, (4 - 23.5)·0.8/40, 0.8) → world (−y, −x, 1 − z)
    np.testing.assert_allclose(p, [0.39, -0.41, 0.2], atol=1e-6)


def test_a_click_on_a_missing_pixel_takes_the_median_of_its_neighbours() -> None:
    snapshot = flat_snapshot()
    snapshot.depth_m[30, 30] = np.nan  # a dropout under the click
    snapshot.depth_m[29, 29] = 5.0  # one outlier in the window: the median ignores it
    p = point_of_click(snapshot, (30, 30), "end_px")
    assert p[2] == pytest.approx(1.0 - DEPTH_M, abs=1e-6)


def test_a_click_where_the_camera_saw_nothing_is_refused() -> None:
    with pytest.raises(MarkRefused, match=r"start_px=\[3, 4\].*no depth there.*click on the back") as refused:
        region_from_marks(flat_snapshot(), (3, 4), (40, 40))
    assert refused.value.field == "start_px"


@pytest.mark.parametrize(
    ("start_px", "end_px", "field", "message"),
    [
        ((64, 10), (40, 40), "start_px", r"start_px=\[64, 10\]: outside the 64 × 48 depth image"),
        ((20, 20), (20, -1), "end_px", r"end_px=\[20, -1\]: outside"),
        ((20, 20), (float("nan"), 3), "end_px", r"end_px=\[nan, 3\]: outside"),
        ((20, 20), ("a", 3), "end_px", r"must be \[column, row\]"),
        ((20, 20), (22, 21), "end_px", r"end_px=\[22, 21\]: the marks are \d+ mm apart"),
    ],
)
def test_bad_clicks_are_refused_naming_the_mark(
    start_px: tuple[float, float], end_px: tuple[float, float], field: str, message: str
) -> None:
    with pytest.raises(MarkRefused, match=message) as refused:
        region_from_marks(flat_snapshot(), start_px, end_px)
    assert refused.value.field == field


def test_levels_must_run_from_the_lower_to_the_higher_vertebra() -> None:
    with pytest.raises(MarkRefused, match="start_level='T1': not below end_level='L5'") as refused:
        region_from_marks(flat_snapshot(), (20, 5), (20, 45), start_level="T1", end_level="L5")
    assert refused.value.field == "start_level"
    with pytest.raises(MarkRefused, match="end_level='X9': not a vertebral level") as refused:
        region_from_marks(flat_snapshot(), (20, 5), (20, 45), end_level="X9")
    assert refused.value.field == "end_level"


def test_good_marks_make_a_region_and_the_snapshot_survives_storage() -> None:
    snapshot = DepthSnapshot.from_npz(flat_snapshot().to_npz())
    region = region_from_marks(snapshot, (31.5, 40), (31.5, 10), "L4", "T2", marked_by="tech-1")
    assert (region.start_level, region.end_level, region.marked_by) == ("L4", "T2", "tech-1")
    assert region.length_mm == pytest.approx(30 * 1e3 * DEPTH_M / K.fy_px, rel=1e-6)  # 30 rows, 20 mm a row
    assert region.start_world_m[0] < region.end_world_m[0]  # image up is world +x here


def test_the_colourised_image_is_bright_where_near() -> None:
    snapshot = flat_snapshot()
    snapshot.depth_m[40:, 40:] = 0.6  # a box nearer the camera
    rgb = snapshot.colourised_rgb()
    assert rgb.shape == (48, 64, 3) and rgb.dtype == np.uint8
    assert rgb[45, 45].sum() > rgb[30, 20].sum() and rgb[2, 2].sum() == 0
