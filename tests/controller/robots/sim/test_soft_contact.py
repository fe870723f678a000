"""The soft skin under a moving patient: the probe feels the skin where it is at that instant of the sim clock."""

from __future__ import annotations

import numpy as np
import pytest

from controller.robots.sim.soft_contact import HeightField, SoftSkinContact, face_samples
from models.phantom.motion import Breathing, PatientMotion, SuddenMovement

K_N_M, C_N_S_M = 5000.0, 150.0


def _flat_skin(motion: PatientMotion | None) -> SoftSkinContact:
    x = np.linspace(-0.2, 0.2, 41)
    y = np.linspace(-0.3, 0.3, 61)
    z = np.zeros((y.size, x.size))
    normals = np.zeros((*z.shape, 3))
    normals[..., 2] = 1.0
    field = HeightField(float(x[0]), float(x[1] - x[0]), float(y[0]), float(y[1] - y[0]), z, normals)
    T = np.eye(4)
    T[:3, 3] = [0.5, 0.0, 0.1]  # the patient somewhere on the table
    return SoftSkinContact(field, T, K_N_M, C_N_S_M, 0.0, face_samples(0.08, 0.015), motion)


def _press(skin: SoftSkinContact, time_s: float, depth_m: float = 0.002) -> float:
    p = np.array([0.5, 0.0, 0.1 - depth_m])  # the face 2 mm into the resting skin, held still
    return skin.wrench(np.eye(3), p, np.zeros(3), np.zeros(3), time_s).normal_force_n


def test_a_still_patient_is_unchanged_by_time() -> None:
    skin = _flat_skin(None)
    assert _press(skin, 0.0) == pytest.approx(K_N_M * 0.002)
    assert _press(skin, 7.3) == pytest.approx(K_N_M * 0.002)


def test_the_rising_back_pushes_harder_on_a_still_probe() -> None:
    step = PatientMotion(None, None, SuddenMovement(at_s=1.0, amplitude_mm=3.0, duration_s=0.4))
    skin = _flat_skin(step)
    assert _press(skin, 0.5) == pytest.approx(K_N_M * 0.002)
    assert _press(skin, 2.0) == pytest.approx(K_N_M * 0.005)  # 2 mm + the 3 mm the back rose
    # Mid-step the skin moves up at its fastest: the damper sees the probe moving into it.
    v_mm_s = step.velocity_mm_s(1.2)[2]
    expected = K_N_M * (0.002 + step.displacement_m(1.2)[2]) + C_N_S_M * v_mm_s / 1000.0
    assert _press(skin, 1.2) == pytest.approx(expected)


def test_breathing_force_follows_the_skin_over_a_breath() -> None:
    motion = PatientMotion(Breathing(amplitude_mm=4.0, rate_per_min=15.0, phase_rad=0.0), None, None)
    skin = _flat_skin(motion)
    t = np.arange(0.0, 4.0, 0.01)
    f = np.array([_press(skin, ti, depth_m=0.004) for ti in t])
    spring = K_N_M * (0.004 + np.array([motion.displacement_m(ti)[2] for ti in t]))
    damper = C_N_S_M * np.array([motion.velocity_m_s(ti)[2] for ti in t])
    assert np.allclose(f, spring + damper)
    assert f.max() - f.min() == pytest.approx(K_N_M * 0.004, rel=0.05)  # ±2 mm of a 5 kN/m back: ±10 N unaided
