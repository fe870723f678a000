"""The scan's geometry, planned from what was measured before anything moves: the scan frame from the region's
marks, the back fitted in it from the depth camera, the sweep along it, the home pose and the safety boxes.

Every refusal here happens with the arm still where it was; its message names what is wrong and what to do.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from controller.dynamics import ArmModel
from controller.errors import RegionError, SurfaceError
from controller.guidance import SurfaceModel, SweepProfile
from controller.safety import Box, MotionLimits, SafetyConfig
from controller.scan.plan import ScanPlan, ScanPlanError
from controller.sensing.region import ScanRegion
from controller.sensing.surface import BackSurface, SurfaceMeasurement, fit_back_surface
from controller.types import FloatArray

# Elbow up, probe down, in front of the base: the seed of the home pose's inverse kinematics.
Q_SEED_DOWN_RAD = np.array([0.48, 0.2, -0.94, 0.0, 0.74, -2.66])
HOME_HEIGHT_M = 0.20  # home pose above the sweep's start point
FIT_HALF_WIDTH_M = 0.10  # the back is fitted this far either side of the line between the marks ...
FIT_MARGIN_M = 0.10  # ... and this far beyond them
MARK_OFF_SURFACE_MM = 20.0  # a mark farther than this from the measured back was not made on the skin
WORKSPACE_HALF_WIDTH_M = 0.15
WORKSPACE_TOP_M = 0.45  # above the highest point of the back
NEAR_PATIENT_TOP_M = 0.02


@dataclass(frozen=True)
class ScanGeometry:
    region: ScanRegion
    T_world_scan: FloatArray  # (4, 4) the scan frame S (controller.sensing.region)
    back: BackSurface  # the fitted back, in S
    surface: SurfaceModel  # heights and normals for the 1 kHz loop
    sweep: SweepProfile  # along S's y [mm]
    T_home: FloatArray  # (4, 4) above the start, probe normal to the skin
    q_home_rad: FloatArray
    safety: SafetyConfig  # every protection on, the boxes from the measured back
    levels: tuple[str, ...]  # the levels the sweep covers (cranial first), if it covers the whole region


def plan_geometry(
    plan: ScanPlan, region: ScanRegion, measurement: SurfaceMeasurement, model: ArmModel, T_world_probe: FloatArray
) -> ScanGeometry:
    T_world_scan = region.T_world_scan()
    length_m = region.length_mm / 1e3
    back = fit_back_surface(
        measurement,
        T_world_scan,
        (-FIT_HALF_WIDTH_M, FIT_HALF_WIDTH_M),
        (-FIT_MARGIN_M, length_m + FIT_MARGIN_M),
    )
    _marks_on_the_back(region, back, T_world_scan)
    margin = plan.sweep_margin_mm
    start_mm, end_mm = -margin, 1e3 * length_m + margin
    full = plan.sweep_limit_mm is None or start_mm + plan.sweep_limit_mm >= end_mm
    if not full:
        assert plan.sweep_limit_mm is not None
        end_mm = start_mm + plan.sweep_limit_mm
    sweep = SweepProfile(start_mm, end_mm, plan.speed_mm_s)
    surface = SurfaceModel(back, T_world_scan, y_range_m=((start_mm - 60) / 1e3, (end_mm + 60) / 1e3))
    safety = _safety_config(back, T_world_scan, sweep)
    start = surface.frame_at(0.0, start_mm / 1e3)
    T_home = np.eye(4)
    T_home[:3, :3] = start.R_world_probe
    T_home[:3, 3] = start.p_world_m + HOME_HEIGHT_M * start.normal_world
    home = model.inverse_kinematics(T_home, Q_SEED_DOWN_RAD)
    if not home.converged:
        raise ScanPlanError(
            f"the home pose above the start mark is out of the arm's reach (IK residual {home.position_error_m:.4f} "
            "m): move the patient closer to the arm or mark the region again"
        )
    end = surface.frame_at(0.0, end_mm / 1e3)
    T_end = np.eye(4)
    T_end[:3, :3], T_end[:3, 3] = end.R_world_probe, end.p_world_m
    if not model.inverse_kinematics(T_end, home.q_rad).converged:
        raise ScanPlanError("the end of the region is out of the arm's reach: move the patient or shorten the region")
    tip = np.asarray(T_world_probe)[:3, 3]
    if not safety.motion.workspace.contains([float(v) for v in tip]):
        raise ScanPlanError(
            f"the probe is at {tip.round(3).tolist()} m, outside the scan's workspace {safety.motion.workspace}: "
            "move the arm above the patient (teach mode) before starting"
        )
    return ScanGeometry(
        region, T_world_scan, back, surface, sweep, T_home, home.q_rad, safety, region.levels if full else ()
    )


def _marks_on_the_back(region: ScanRegion, back: BackSurface, T_world_scan: FloatArray) -> None:
    T_scan_world = np.linalg.inv(T_world_scan)
    for name, point in (("start", region.start_world_m), ("end", region.end_world_m)):
        p = T_scan_world[:3, :3] @ np.asarray(point) + T_scan_world[:3, 3]
        off_mm = 1e3 * abs(float(p[2] - back.skin_height_m(p[0], p[1])))
        if off_mm > MARK_OFF_SURFACE_MM:
            raise RegionError(
                f"the {name} mark is {off_mm:.0f} mm off the back the depth camera sees (at most "
                f"{MARK_OFF_SURFACE_MM:.0f} mm): place the probe on the skin over the {name} vertebra and mark it again"
            )


def _safety_config(back: BackSurface, T_world_scan: FloatArray, sweep: SweepProfile) -> SafetyConfig:
    """Workspace and near-patient boxes (world-axis-aligned) around the swept part of the measured back."""
    y0, y1 = (sweep.start_y_mm - 60) / 1e3, (sweep.end_y_mm + 60) / 1e3
    xs = np.linspace(-0.06, 0.06, 7)
    ys = np.linspace(sweep.start_y_mm / 1e3, sweep.end_y_mm / 1e3, 40)
    heights = back.skin_height_m(xs[:, None], ys[None, :])
    if not np.all(np.isfinite(heights)):
        raise SurfaceError("the fitted back has gaps along the sweep; capture the depth image again")
    top = float(np.max(heights))
    w = WORKSPACE_HALF_WIDTH_M

    def box(z_top: float) -> Box:
        corners = np.array([[x, y, z] for x in (-w, w) for y in (y0, y1) for z in (-0.03, z_top)])
        world = corners @ T_world_scan[:3, :3].T + T_world_scan[:3, 3]
        lo, hi = world.min(axis=0), world.max(axis=0)
        return Box(lo_m=(float(lo[0]), float(lo[1]), float(lo[2])), hi_m=(float(hi[0]), float(hi[1]), float(hi[2])))

    return SafetyConfig(
        motion=MotionLimits(workspace=box(top + WORKSPACE_TOP_M), near_patient=box(top + NEAR_PATIENT_TOP_M))
    )


def arm_polyline(model: ArmModel, q_rad: FloatArray) -> FloatArray:
    """(K, 3) [m] the arm's joint origins and the probe tip, base first: the depth camera's self-filter."""
    import pinocchio as pin

    pin.framesForwardKinematics(model.model, model.data, q_rad)
    joints = [np.array(model.data.oMi[i].translation) for i in range(1, model.model.njoints)]
    tip = np.array(model.data.oMf[model.tip_frame_id].translation)
    base = np.array(model.base_xyz_m, dtype=float)
    return np.vstack([base, *joints, tip])
