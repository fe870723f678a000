"""The composition root of a scan: from the robot the backend names to the parts the scan job is given.

Everything the system knows of a set-up comes from the robot's record (kind, address, calibrations) and, for the
simulated robot only, from the world on its table (``phantom_dir``). This is the one place that chooses between the
simulated world (``controller.world``) and hardware drivers; the scan job never does.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from controller.errors import CalibrationError, ConfigError
from controller.robots.config import ROBOT_KINDS
from controller.scan.parts import ScanParts
from controller.sensing.calibration import CameraCalibration, ProbeCalibration, parse_calibration
from controller.sensing.region import ScanRegion

# Robot kinds the scan job drives end to end. A scan on any other kind is refused at the request (the backend
# checks this list), never run on a simulation in its stead.
SCAN_READY_KINDS: tuple[str, ...] = ("sim",)


class RobotNotScanReady(ConfigError):
    """The robot's kind is not yet driven end to end by the scan job."""


@dataclass(frozen=True)
class RobotRecord:
    """What the backend knows of a robot (``robots`` table): its kind, name, address and calibrations."""

    kind: str
    name: str = "sim"
    address: str | None = None
    calibration: dict[str, Any] = field(default_factory=dict)

    @classmethod
    def from_params(cls, params: dict[str, Any] | None) -> RobotRecord:
        params = params or {"kind": "sim"}
        kind = params.get("kind", "sim")
        if kind not in ROBOT_KINDS:
            raise ConfigError(f"robot.kind={kind!r} is not known; allowed: {', '.join(ROBOT_KINDS)}")
        return cls(kind, params.get("name") or kind, params.get("address"), dict(params.get("calibration") or {}))

    def probe_calibration(self) -> ProbeCalibration | None:
        return _calibration(self, "probe", ProbeCalibration)

    def camera_calibration(self) -> CameraCalibration | None:
        return _calibration(self, "camera", CameraCalibration)


def _calibration(robot: RobotRecord, key: str, kind: type[Any]) -> Any:
    document = robot.calibration.get(key)
    if document is None:
        return None
    calibration = parse_calibration(document, robot=robot.name)
    if not isinstance(calibration, kind):
        raise CalibrationError(f"robot {robot.name!r}: its {key} calibration is a {type(calibration).__name__}")
    return calibration


def check_scan_ready(kind: str) -> None:
    if kind not in SCAN_READY_KINDS:
        raise RobotNotScanReady(
            f"robot kind {kind!r} is not yet driven end to end by the scan job (ready: {', '.join(SCAN_READY_KINDS)}); "
            "a scan on it would not run on the arm, so it is refused"
        )


def scan_parts(
    robot: RobotRecord, *, phantom_dir: Path | None, region: ScanRegion | None, world: dict[str, Any]
) -> ScanParts:
    """The parts for a scan on ``robot``. ``phantom_dir`` is the simulated table's patient (sim only); ``world``
    overrides the simulated world's settings (tests: injected sensor errors)."""
    check_scan_ready(robot.kind)
    if robot.kind == "sim":
        from controller.world import WorldConfig
        from controller.world.parts import sim_scan_parts
        from controller.world.sim_world import SimWorld

        if phantom_dir is None:
            raise ConfigError(
                "scan on the sim robot: no phantom on its table (set the worker's job_params.phantom_dir)"
            )
        sim = SimWorld(WorldConfig.from_json(Path(phantom_dir), world))
        return sim_scan_parts(
            sim,
            robot=robot.name,
            probe_calibration=robot.probe_calibration(),
            camera_calibration=robot.camera_calibration(),
            region=region,
        )
    raise RobotNotScanReady(f"robot kind {robot.kind!r} has no scan parts yet")  # pragma: no cover
