import numpy as np
import pytest

from models.errors import PoseError
from models.phantom import Phantom
from models.ultrasound import UltrasoundFrame, UltrasoundSimulator, probe_pose_on_skin


def _on_tip(
    phantom: Phantom,
    sim: UltrasoundSimulator,
    level: str,
    dx: float = 0.0,
    dy: float = 0.0,
    force: float = 10.0,
    tilt: float = 0.0,
) -> UltrasoundFrame:
    tip = phantom.vertebra(level).sp_tip_mm
    press = force / phantom.contact_stiffness_n_m * 1000.0
    T = probe_pose_on_skin(phantom, tip[0] + dx, tip[1] + dy, press_mm=press, tilt_lateral_deg=tilt)
    return sim.render(T, force)


def test_frame_shape_dtype_and_spacing(phantom: Phantom, sim: UltrasoundSimulator) -> None:
    frame = _on_tip(phantom, sim, "L3")
    assert frame.image.shape == (480, 640) and frame.image.dtype == np.uint8
    assert frame.pixel_spacing_mm == (0.125, 0.125)


def test_same_pose_gives_the_same_image_even_from_a_new_simulator(phantom: Phantom, sim: UltrasoundSimulator) -> None:
    a = _on_tip(phantom, sim, "T8", dx=3.0)
    b = _on_tip(phantom, sim, "T8", dx=3.0)
    c = _on_tip(phantom, UltrasoundSimulator(phantom), "T8", dx=3.0)
    np.testing.assert_array_equal(a.image, b.image)
    np.testing.assert_array_equal(a.image, c.image)


def test_speckle_is_fixed_in_tissue_so_a_small_step_keeps_it_correlated(
    phantom: Phantom, sim: UltrasoundSimulator
) -> None:
    # 0.1 mm is a frame at 1 mm/s and 10 frames/s; the elevation beam (~1 mm) decorrelates speckle beyond that.
    a = _on_tip(phantom, sim, "L2", dy=4.0).image[60:140].astype(float)  # tissue above the bone
    b = _on_tip(phantom, sim, "L2", dy=4.1).image[60:140].astype(float)
    far = _on_tip(phantom, sim, "L2", dy=9.0).image[60:140].astype(float)
    near_r = np.corrcoef(a.ravel(), b.ravel())[0, 1]
    far_r = np.corrcoef(a.ravel(), far.ravel())[0, 1]
    assert near_r > 0.7 and far_r < 0.3


def test_spinous_process_is_centred_with_a_bright_cap_and_full_shadow(
    phantom: Phantom, sim: UltrasoundSimulator
) -> None:
    frame = _on_tip(phantom, sim, "L3")
    sp = frame.spinous
    assert sp is not None and sp.level == "L3" and frame.sp_in_view
    assert abs(sp.lateral_mm) < 1.0
    # The plane passes through the tip, so the top of the cut is the tip itself, seen from the face.
    T = frame.T_patient_probe
    tip_in_probe_mm = T[:3, :3].T @ (phantom.vertebra("L3").sp_tip_mm - T[:3, 3] * 1000.0)
    assert sp.depth_mm == pytest.approx(tip_in_probe_mm[2], abs=0.3)
    assert sp.lateral_mm == pytest.approx(tip_in_probe_mm[0], abs=0.3)
    assert 15.0 < sp.depth_mm < 21.0  # 20 mm of tissue, a little indented by the probe
    r, c = round(sp.row_px), round(sp.col_px)
    img = frame.image.astype(float)
    cap = img[r : r + 8, c - 4 : c + 5].mean()
    above = img[r - 60 : r - 20, c - 4 : c + 5].mean()
    shadow = img[r + 40 : r + 120, c - 4 : c + 5].mean()
    assert cap > above + 40.0
    assert shadow < 0.3 * above


def test_between_vertebrae_there_is_no_spinous_process(phantom: Phantom, sim: UltrasoundSimulator) -> None:
    l3, l4 = phantom.vertebra("L3").sp_tip_mm, phantom.vertebra("L4").sp_tip_mm
    mid_y = float((l3[1] + l4[1]) / 2.0)
    T = probe_pose_on_skin(phantom, float(phantom.skin.midline_mm(mid_y)[0]), mid_y, press_mm=2.0)
    frame = sim.render(T, 10.0)
    assert frame.spinous is None and not frame.sp_in_view
    centre = frame.image[150:300, 300:340].astype(float).mean()
    assert centre > 40.0  # no shadow on the midline


def test_off_centre_probe_moves_the_process_towards_image_plus_x(phantom: Phantom, sim: UltrasoundSimulator) -> None:
    # Probe moved 15 mm to the patient's right; probe +x points to the patient's left, so the process is at +x
    # (a little less than 15 mm: off the midline the skin, and so the probe, leans).
    frame = _on_tip(phantom, sim, "L3", dx=15.0)
    assert frame.spinous is not None
    assert frame.spinous.lateral_mm == pytest.approx(15.0, abs=3.0)
    assert frame.spinous.col_px > 319.5 + 90


def test_low_force_and_tilt_degrade_the_image(phantom: Phantom, sim: UltrasoundSimulator) -> None:
    good = _on_tip(phantom, sim, "L3")
    weak = _on_tip(phantom, sim, "L3", force=1.5)
    tilted = _on_tip(phantom, sim, "L3", tilt=12.0)
    assert good.coupled_fraction == 1.0 and good.force_factor == 1.0
    assert weak.force_factor < 0.3
    tissue = slice(40, 150)
    assert weak.image[tissue].mean() < 0.5 * good.image[tissue].mean()
    assert tilted.coupled_fraction < 0.8
    lost = ~tilted.coupled_columns
    assert tilted.image[tissue][:, lost].mean() < 0.3 * good.image[tissue][:, lost].mean()


def test_half_resolution_rendering_is_upsampled_to_640_by_480(phantom: Phantom) -> None:
    from models.ultrasound import UltrasoundConfig

    half = UltrasoundSimulator(phantom, UltrasoundConfig(render_scale=0.5))
    frame = _on_tip(phantom, half, "L3")
    assert frame.image.shape == (480, 640) and frame.coupled_columns.shape == (640,)
    assert frame.spinous is not None and abs(frame.spinous.lateral_mm) < 1.0


def _far_away() -> np.ndarray:
    T = np.eye(4)
    T[:3, 3] = [0.0, 0.0, 5.0]
    return T


@pytest.mark.parametrize(
    "T",
    [np.eye(3), np.diag([1.0, 1.0, -1.0, 1.0]), np.full((4, 4), np.nan), np.diag([1.0, 2.0, 1.0, 1.0]), _far_away()],
    ids=["3x3", "reflection", "nan", "not-orthonormal", "5-m-away"],
)
def test_bad_poses_are_refused(sim: UltrasoundSimulator, T: np.ndarray) -> None:
    with pytest.raises(PoseError):
        sim.render(T, 10.0)
