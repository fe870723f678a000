"""The probe stays normal to the skin when the fitted back is off: the contact force's direction corrects it."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from controller.guidance.normal import NormalCorrection
from controller.robots.sim.soft_contact import HeightField, SoftSkinContact, face_samples
from controller.scan.job import ScanJob
from controller.scan.plan import ScanPlan
from controller.sensing.surface import SurfaceMeasurement
from controller.types import FloatArray
from tests.controller.sim_parts import sim_parts

R_DOWN = np.array([[-1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, -1.0]])  # probe down, y along world y


def _flat_skin() -> SoftSkinContact:
    z = np.zeros((81, 81))
    normals = np.zeros((81, 81, 3))
    normals[..., 2] = 1.0
    field = HeightField(-0.2, 0.005, -0.2, 0.005, z, normals)
    return SoftSkinContact(field, np.eye(4), 5000.0, 150.0, 0.05, face_samples(0.08, 0.015))


def _angle_deg(R: FloatArray, normal: FloatArray) -> float:
    return math.degrees(math.acos(float(np.clip(-R[:, 2] @ normal, -1.0, 1.0))))


@pytest.mark.parametrize("tilt", [(0.0, 10.0), (10.0, 0.0), (-7.0, 6.0)])
def test_a_tilted_reference_converges_to_the_skin_normal(tilt: tuple[float, float]) -> None:
    """A probe that follows its reference exactly, pressing 9 N on a flat soft back, its reference tilted about the
    probe's x and y axes: the correction from the force's direction brings the axis onto the normal."""
    skin, correction = _flat_skin(), NormalCorrection(friction_mu=0.05)
    R_fit = R_DOWN @ pin.exp3(np.radians([tilt[0], tilt[1], 0.0]))
    dt = 1e-3
    for _ in range(8000):
        R = correction.apply(R_fit)
        depth = 9.0 / 5000.0  # pressing ~9 N
        wrench = skin.wrench(R, np.array([0.0, 0.0, -depth]), np.zeros(3), np.zeros(3))
        correction.update(R, np.zeros(3), np.r_[wrench.force_world_n, wrench.moment_tip_world_nm], dt)
    assert _angle_deg(correction.apply(R_fit), np.array([0.0, 0.0, 1.0])) < 0.5


@pytest.mark.parametrize("direction", [(0.0, 1.0, 0.0), (1.0, 0.0, 0.0), (0.6, -0.8, 0.0)])
def test_the_probe_friction_is_not_taken_for_a_tilt(direction: tuple[float, float, float]) -> None:
    """Sliding on the gel drags the force's direction by atan(μ) ≈ 2.9° (along the sweep, or sideways while the
    lateral guidance moves the probe); the friction model takes it off, so an aligned probe is left aligned."""
    correction = NormalCorrection(friction_mu=0.05)
    sliding = np.asarray(direction)
    force = np.array([0.0, 0.0, 9.0]) - 0.05 * 9.0 * sliding
    for k in range(5000):  # the probe follows its reference, sliding at 3 mm/s
        wrench = np.r_[force, 0.0, 0.0, 0.0]
        correction.update(correction.apply(R_DOWN), 3e-3 * 1e-3 * k * sliding, wrench, 1e-3)
    assert _angle_deg(correction.apply(R_DOWN), np.array([0.0, 0.0, 1.0])) < 0.1


@dataclass
class RolledBack:
    """The depth camera's points turned about the line between the region's marks: the fitted back is rolled by
    ``roll_deg`` (as a camera whose extrinsic calibration is off about that axis would give it)."""

    inner: object
    start_world_m: FloatArray
    axis_world: FloatArray
    roll_deg: float

    def measure(self, arm_points_world_m: FloatArray) -> SurfaceMeasurement:
        m = self.inner.measure(arm_points_world_m)  # type: ignore[attr-defined]
        R = pin.exp3(math.radians(self.roll_deg) * self.axis_world)
        points = (m.points_world_m - self.start_world_m) @ R.T + self.start_world_m
        return SurfaceMeasurement(points, m.time_s, m.camera, m.pixels_valid, m.pixels_on_arm)


def _face_normal(world: object, T_world_probe: FloatArray) -> FloatArray:
    """The true skin's normal under the probe face: the plane fitted to the skin's heights over the 80 × 15 mm
    footprint (what "sitting flat" means for a wide face on a curved back), world axes."""
    T_pw = np.linalg.inv(world.T_world_patient)  # type: ignore[attr-defined]
    u, v = np.meshgrid(np.linspace(-0.04, 0.04, 17), np.linspace(-0.0075, 0.0075, 5))
    R = T_pw[:3, :3] @ T_world_probe[:3, :3]
    centre = T_pw[:3, :3] @ T_world_probe[:3, 3] + T_pw[:3, 3]
    xy = centre[:2] + u.reshape(-1, 1) * R[:2, 0] + v.reshape(-1, 1) * R[:2, 1]
    z = world.phantom.skin_height_m(xy[:, 0], xy[:, 1]).reshape(-1)  # type: ignore[attr-defined]
    A = np.column_stack((xy, np.ones(len(z))))
    (gx, gy, _), *_ = np.linalg.lstsq(A, z, rcond=None)
    n = np.array([-gx, -gy, 1.0])
    return world.T_world_patient[:3, :3] @ (n / np.linalg.norm(n))  # type: ignore[attr-defined, no-any-return]


def _sweep_angles(phantom_dir: Path, roll_deg: float, correct: bool) -> tuple[FloatArray, float]:
    import dataclasses

    parts = sim_parts(phantom_dir)
    world = parts.ultrasound.world  # type: ignore[attr-defined]
    region = parts.region
    start = np.asarray(region.start_world_m)
    axis = np.asarray(region.T_world_scan()[:3, 1])
    parts = dataclasses.replace(parts, surface=RolledBack(parts.surface, start, axis, roll_deg))
    plan = ScanPlan(target_force_n=9.0, imaging="inline", sweep_limit_mm=30.0, correct_normal=correct)
    job = ScanJob.prepared(plan, parts)
    # How far the fitted back's normal is off the true one, over the start mark.
    T_ws = job.geometry.T_world_scan
    fitted = T_ws[:3, :3] @ job.geometry.back.skin_normal(0.0, 0.0).reshape(3)
    mark = np.linalg.inv(world.T_world_patient) @ np.r_[start, 1.0]
    true = world.phantom.skin_normal(np.array([mark[0]]), np.array([mark[1]])).reshape(3)
    fit_deg = math.degrees(math.acos(float(np.clip(fitted @ true, -1.0, 1.0))))
    job.start()
    angles = []
    while not job.done:
        job.step()
        if job.procedure.status.phase.value == "sweep":
            truth = world.probe_truth()
            normal = _face_normal(world, truth.T_world_probe)
            angles.append(_angle_deg(truth.T_world_probe[:3, :3], normal))
    job.close()
    return np.asarray(angles), fit_deg


@pytest.mark.slow
@pytest.mark.parametrize("roll_deg", [10.0, -10.0])
def test_with_the_fitted_back_rolled_10_deg_the_probe_ends_within_2_deg_of_the_true_normal(
    phantom_dir: Path, roll_deg: float
) -> None:
    angles, fit_tilt_deg = _sweep_angles(phantom_dir, roll_deg, correct=True)
    assert 8.0 < fit_tilt_deg < 12.0, "the fitted back was really off"
    second_half = angles[len(angles) // 2 :]
    assert second_half.max() < 2.0, f"probe off the true normal by up to {second_half.max():.2f}°"


@pytest.mark.slow
def test_without_the_correction_the_probe_would_follow_the_rolled_fit(phantom_dir: Path) -> None:
    angles, _ = _sweep_angles(phantom_dir, 10.0, correct=False)
    assert np.median(angles) > 5.0  # the orientation impedance yields a little to the skin, not 10°
