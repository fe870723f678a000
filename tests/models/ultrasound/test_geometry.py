import numpy as np

from models.phantom import Phantom
from models.ultrasound import ProbeGeometry, probe_pose_on_skin, probe_pose_on_skin_m, skin_frame


def test_pixel_map_spans_80_by_60_mm_and_round_trips() -> None:
    g = ProbeGeometry()
    assert (g.aperture_mm, g.depth_mm, g.centre_col) == (80.0, 60.0, 319.5)
    corners = g.pixel_to_probe_m(np.array([-0.5, 479.5]), np.array([-0.5, 639.5]))
    np.testing.assert_allclose(corners, [[-0.040, 0.0, 0.0], [0.040, 0.0, 0.060]], atol=1e-12)
    rows, cols = np.meshgrid(np.linspace(0, 479, 7), np.linspace(0, 639, 9))
    r, c = g.probe_m_to_pixel(g.pixel_to_probe_m(rows, cols))
    np.testing.assert_allclose(r, rows, atol=1e-9)
    np.testing.assert_allclose(c, cols, atol=1e-9)


def test_probe_frame_is_right_handed_with_y_cranial_and_z_into_the_back(phantom: Phantom) -> None:
    R = skin_frame(phantom, 0.0, 100.0)
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
    assert np.linalg.det(R) > 0.999
    assert R[1, 1] > 0.9  # probe y ~ patient cranial
    assert R[2, 2] < -0.9  # probe z ~ into the back (-z_P)
    assert R[0, 0] < -0.9  # hence probe +x = image +x ~ the patient's left


def test_resting_probe_touches_the_skin_without_cutting_into_it(phantom: Phantom) -> None:
    T = probe_pose_on_skin(phantom, 5.0, 150.0)
    g = ProbeGeometry()
    face = g.pixel_to_patient_m(T, np.full(9, -0.5), np.linspace(-0.5, 639.5, 9))
    gap_m = face[:, 2] - phantom.skin_height_m(face[:, 0], face[:, 1])
    assert gap_m.min() > -1e-4 and gap_m.min() < 1e-3
    pressed = probe_pose_on_skin(phantom, 5.0, 150.0, press_mm=3.0)
    np.testing.assert_allclose(T[:3, 3] - pressed[:3, 3], -0.003 * T[:3, 2], atol=1e-9)


def test_si_pose_helper_matches_the_millimetre_one(phantom: Phantom) -> None:
    a = probe_pose_on_skin(phantom, 5.0, 150.0, tilt_lateral_deg=3.0, press_mm=2.0)
    b = probe_pose_on_skin_m(phantom, 0.005, 0.150, tilt_lateral_rad=np.radians(3.0), press_m=0.002)
    np.testing.assert_allclose(a, b, atol=1e-12)
