"""What a scan is given: the robot and the sensors of the set-up it runs on, and their calibrations.

The same ``ScanJob`` drives the simulation and the real arm; it cannot tell which, because everything it knows of
the patient comes through these parts. Tests and fault injection pass their own parts (a fault-injecting robot, a
dying detector, a contradictory solver) through the same constructor; nothing swaps a job's attributes later.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol

from controller.qp.solvers import QpSolver
from controller.robots.base import Robot
from controller.scan.detection import DetectionPipeline
from controller.sensing.calibration import ProbeCalibration
from controller.sensing.region import ScanRegion
from controller.sensing.surface import SurfaceSource
from controller.sensing.ultrasound import UltrasoundSource
from controller.types import FloatArray


class TrackedFrameSink(Protocol):
    """Where the scan's tracked frames go as they are taken, e.g. 3D Slicer (``controller.interop.slicer_stream``).
    Poses are in the robot's base frame [mm]; times are seconds since 1970. Never blocks the control loop."""

    def frame(
        self, pixels: Any, T_reference_image_mm: FloatArray, T_reference_probe_mm: FloatArray, time_utc_s: float
    ) -> None: ...

    def state(self, state: str, time_utc_s: float) -> None: ...

    def close(self) -> None: ...


@dataclass(frozen=True)
class ScanParts:
    robot: Robot  # SimRobot, XArmRobot, a fault-injecting wrapper: the job cannot tell
    ultrasound: UltrasoundSource  # simulated probe, OpenIGTLink client, frame grabber
    surface: SurfaceSource  # depth camera (simulated or RealSense) -> the back in the robot frame
    region: ScanRegion  # start and end marked by a person (or the simulated technician)
    calibration: ProbeCalibration  # image <-> probe, image lag; versioned, per robot and probe
    detection: DetectionPipeline | None = None  # default: the shipped detector, as ScanPlan.imaging says
    solver: QpSolver | None = None  # default: the controller's configured solver
    wrap_procedure: Callable[[Any], Any] | None = None  # fault injection: a wrapper around the scan procedure
    tracked_frames: TrackedFrameSink | None = None  # e.g. the robot's 3D Slicer stream, when it is switched on
