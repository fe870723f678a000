"""The simulated set-up's parts for a scan: the sim robot, the simulated scanner, the depth camera on its stand, the
technician's marks, and the calibrations (nominal unless a test gives its own)."""

from __future__ import annotations

from controller.scan.parts import ScanParts
from controller.sensing.calibration import CameraCalibration, ProbeCalibration
from controller.sensing.region import ScanRegion
from controller.sensing.surface import DepthCameraSurface
from controller.world.depth_camera import SimDepthCamera
from controller.world.probe import SimUltrasoundSource
from controller.world.sim_world import SimWorld
from controller.world.technician import SimTechnician

SIM_ROBOT = "sim"  # the calibrations' robot name for the simulated arm
SIM_PROBE = "sim-linear-7.5MHz"


def nominal_probe_calibration(robot: str = SIM_ROBOT) -> ProbeCalibration:
    """The simulated probe's data-sheet geometry (640 × 480 at 0.125 mm) and no image lag."""
    return ProbeCalibration(robot=robot, probe=SIM_PROBE)


def sim_scan_parts(
    world: SimWorld,
    *,
    robot: str = SIM_ROBOT,
    probe_calibration: ProbeCalibration | None = None,
    camera_calibration: CameraCalibration | None = None,
    region: ScanRegion | None = None,
) -> ScanParts:
    camera = SimDepthCamera(world)
    return ScanParts(
        robot=world.robot,
        ultrasound=SimUltrasoundSource(world),
        surface=DepthCameraSurface(camera, camera_calibration or camera.nominal_calibration(robot)),
        region=region or SimTechnician(world).mark_region(),
        calibration=probe_calibration or nominal_probe_calibration(robot),
    )
