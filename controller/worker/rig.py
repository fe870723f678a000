"""The composition root of a scan: from the robot the backend names to the parts the scan job is given.

Everything the system knows of a set-up comes from the robot's record (kind, address, calibrations) and, for the
simulated robot only, from the world on its table (``phantom_dir``). This is the one place that chooses between the
simulated world (``controller.world``) and hardware drivers; the scan job never does.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any

from controller.errors import CalibrationError, ConfigError, RegionError
from controller.interop.slicer_stream import SlicerStream, SlicerStreamConfig, open_slicer_stream
from controller.robots.config import ROBOT_KINDS
from controller.scan.parts import ScanParts
from controller.scan.plan import ScanPlan
from controller.scan.recording import RecordedScan
from controller.sensing.calibration import CameraCalibration, ProbeCalibration, parse_calibration
from controller.sensing.marks import DepthSnapshot, RegionDocument
from controller.sensing.region import ScanRegion

# Robot kinds the scan job drives end to end. A scan on any other kind is refused at the request (the backend
# checks this list), never run on a simulation in its stead.
SCAN_READY_KINDS: tuple[str, ...] = ("sim",)
TEACH_READY_KINDS: tuple[str, ...] = ("sim",)  # kinds whose teach mode the console records from end to end
DEPTH_CAMERA_KINDS: tuple[str, ...] = ("sim",)  # kinds whose depth camera the console can take a snapshot from


class NoDepthCameraDriver(ConfigError):
    """The robot's set-up has no depth camera driver the console can take a snapshot with."""


class RobotNotScanReady(ConfigError):
    """The robot's kind is not yet driven end to end by the scan job."""


@dataclass(frozen=True)
class RobotRecord:
    """What the backend knows of a robot (``robots`` table): its kind, name, address and calibrations, and its 3D
    Slicer stream (``SlicerStreamConfig``'s fields; None: off)."""

    kind: str
    name: str = "sim"
    address: str | None = None
    calibration: dict[str, Any] = field(default_factory=dict)
    slicer_stream: dict[str, Any] | None = None

    @classmethod
    def from_params(cls, params: dict[str, Any] | None) -> RobotRecord:
        params = params or {"kind": "sim"}
        kind = params.get("kind", "sim")
        if kind not in ROBOT_KINDS:
            raise ConfigError(f"robot.kind={kind!r} is not known; allowed: {', '.join(ROBOT_KINDS)}")
        stream = params.get("slicer_stream")
        return cls(
            kind,
            params.get("name") or kind,
            params.get("address"),
            dict(params.get("calibration") or {}),
            None if stream is None else dict(stream),
        )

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
        parts = sim_scan_parts(
            sim,
            robot=robot.name,
            probe_calibration=robot.probe_calibration(),
            camera_calibration=robot.camera_calibration(),
            region=region,
        )
        return replace(parts, tracked_frames=tracked_frames_out(robot))
    raise RobotNotScanReady(f"robot kind {robot.kind!r} has no scan parts yet")  # pragma: no cover


def slicer_stream_config(robot: RobotRecord) -> SlicerStreamConfig:
    """The robot's 3D Slicer stream as its record sets it (off when never set); bad settings name the field."""
    try:
        return SlicerStreamConfig(**(robot.slicer_stream or {}))
    except TypeError as error:
        setting = robot.slicer_stream
        raise ConfigError(f"robot {robot.name!r}: slicer_stream {setting!r} is not usable: {error}") from None


def tracked_frames_out(robot: RobotRecord) -> SlicerStream | None:
    """Where the scan's tracked frames go: the robot's Slicer stream when it is switched on (a listening server the
    scan closes when it ends), else nowhere."""
    return open_slicer_stream(slicer_stream_config(robot))


def depth_snapshot(
    robot: RobotRecord, *, phantom_dir: Path | None, world: dict[str, Any] | None = None
) -> DepthSnapshot:
    """One depth image of the patient on ``robot``'s table, for a person to mark the scan region on. Blocks while
    the simulator renders (~1 s): call it off the event loop."""
    if robot.kind not in DEPTH_CAMERA_KINDS:
        raise NoDepthCameraDriver(
            f"no depth camera driver for kind {robot.kind} yet (depth images: {', '.join(DEPTH_CAMERA_KINDS)}); "
            "the simulated technician marks the region, or mark it in teach mode"
        )
    from controller.world import WorldConfig
    from controller.world.depth_camera import SimDepthCamera
    from controller.world.sim_world import SimWorld

    if phantom_dir is None:
        raise ConfigError(
            "depth image on the sim robot: no phantom on its table (set the worker's job_params.phantom_dir)"
        )
    sim = SimWorld(WorldConfig.from_json(Path(phantom_dir), dict(world or {})))
    camera = SimDepthCamera(sim)
    calibration = robot.camera_calibration() or camera.nominal_calibration(robot.name)
    sim.robot.connect()
    try:
        frame = camera.capture()
    finally:
        sim.robot.disconnect()
    return DepthSnapshot(frame.depth_m, frame.intrinsics, calibration.matrix, camera.name)


PLAN_FIELDS = tuple(f.name for f in fields(ScanPlan))
PARTS_FIELDS = ("robot", "phantom_dir", "region", "world")  # what the parts are built from
IGNORED_FIELDS = ("scan_id", "reference", "duration_s")  # the backend's, or the board job's


def scan_job(params: dict[str, Any]) -> RecordedScan:
    """The worker's parameters (``SONOSPINE_WORKER__JOB_PARAMS`` merged with the scan's) as a recorded scan: its
    plan now (validated before anything starts), its parts when it starts."""
    unknown = set(params) - set(PLAN_FIELDS) - set(PARTS_FIELDS) - set(IGNORED_FIELDS)
    if unknown:
        allowed = sorted((*PLAN_FIELDS, *PARTS_FIELDS))
        raise ConfigError(f"scan job: unknown parameter(s) {sorted(unknown)}; allowed: {allowed}")
    if params.get("target_force_n") is None:
        raise ConfigError("scan job: missing parameter target_force_n")
    plan_fields = {k: params[k] for k in PLAN_FIELDS if params.get(k) is not None}
    if "gains_file" in plan_fields:
        plan_fields["gains_file"] = Path(plan_fields["gains_file"])
    plan = ScanPlan(**plan_fields)
    robot = RobotRecord.from_params(params.get("robot"))
    check_scan_ready(robot.kind)  # refused before anything starts, not after
    slicer_stream_config(robot)  # likewise a stream setting that cannot be used
    region = region_from_json(params["region"]) if params.get("region") else None
    phantom_dir = Path(params["phantom_dir"]) if params.get("phantom_dir") else None
    world = dict(params.get("world") or {})

    def make_parts() -> ScanParts:
        return scan_parts(robot, phantom_dir=phantom_dir, region=region, world=world)

    scan = RecordedScan(plan, make_parts)
    scan.robot_record = {"kind": robot.kind, "name": robot.name, "address": robot.address}
    return scan


def region_from_json(document: RegionDocument | dict[str, Any]) -> ScanRegion:
    """A region as the backend sends it (the marks a person made in the console or in teach mode); errors name the
    field."""
    if not isinstance(document, dict):
        raise ConfigError(f"scan job: region must be an object {sorted(RegionDocument.__annotations__)}")
    unknown = set(document) - set(RegionDocument.__annotations__)
    if unknown:
        raise ConfigError(
            f"scan job: unknown region field(s) {sorted(unknown)}; allowed: {sorted(RegionDocument.__annotations__)}"
        )
    points = {name: _point(document, name) for name in ("start_world_m", "end_world_m")}
    try:
        return ScanRegion(
            start_world_m=points["start_world_m"],
            end_world_m=points["end_world_m"],
            start_level=str(document.get("start_level", "L5")),
            end_level=str(document.get("end_level", "T1")),
            marked_by=str(document.get("marked_by", "technician")),
        )
    except RegionError as error:
        raise ConfigError(f"scan job: region is not usable: {error}") from error


def _point(document: RegionDocument | dict[str, Any], name: str) -> tuple[float, float, float]:
    value: Any = document.get(name)
    try:
        x, y, z = (float(v) for v in value)
    except (TypeError, ValueError):
        raise ConfigError(f"scan job: region.{name}={value!r} must be a point [x, y, z] in metres") from None
    return x, y, z
