from __future__ import annotations

import datetime as dt
import ipaddress
from collections.abc import Sequence
from typing import Annotated, Any, Literal, Self

import numpy as np
from pydantic import Field, StringConstraints, model_validator

from backend.db.tables import RobotKind
from backend.errors import AddressNotAllowed
from backend.schemas.calibrations import CurrentCalibrations
from backend.schemas.common import Finite, Name64, PublicSchema, Schema, Text500
from backend.schemas.slicer_stream import SlicerStreamSettings
from controller import limits

Address = Annotated[str, StringConstraints(pattern=r"^[A-Za-z0-9]([A-Za-z0-9.-]{0,252}[A-Za-z0-9])?$")]
Row4 = Annotated[list[Finite], Field(min_length=4, max_length=4)]


CALIBRATION_DOCUMENT_KEYS = ("probe", "camera")
CalibrationDocument = dict[str, Any]


class Calibration(Schema):
    """What was measured on this arm; absent fields fall back to the robot model's nominal values.

    ``probe`` and ``camera`` are the current ``sonospine.calibration/1`` documents. They are shown here so the
    record round-trips, but changed only by ``POST /robots/{id}/calibrations`` (validated, versioned): a robot's
    create refuses them, its update accepts them only unchanged and otherwise leaves them as they are.
    """

    T_flange_probe: Annotated[list[Row4], Field(min_length=4, max_length=4)] | None = Field(
        None, description="4×4 homogeneous transform flange → probe tip [m]"
    )
    ft_bias: Annotated[list[Finite], Field(min_length=6, max_length=6)] | None = Field(
        None, description="F/T sensor offset (6,) [N, N·m]"
    )
    probe_mass_kg: Annotated[float, Field(gt=0, le=5, allow_inf_nan=False)] | None = None
    notes: Text500 = ""
    probe: CalibrationDocument | None = Field(
        None, description="current probe calibration (read-only here: POST /robots/{id}/calibrations)"
    )
    camera: CalibrationDocument | None = Field(
        None, description="current camera calibration (read-only here: POST /robots/{id}/calibrations)"
    )

    @model_validator(mode="after")
    def _physical(self) -> Self:
        if self.T_flange_probe is not None:
            if self.T_flange_probe[3] != [0.0, 0.0, 0.0, 1.0]:
                raise ValueError(f"T_flange_probe's last row must be [0, 0, 0, 1], got {self.T_flange_probe[3]}")
            T = np.asarray(self.T_flange_probe)
            error = float(np.abs(T[:3, :3].T @ T[:3, :3] - np.eye(3)).max())
            if error > limits.CALIBRATION_ROTATION_TOLERANCE or np.linalg.det(T[:3, :3]) <= 0:
                raise ValueError(
                    f"T_flange_probe's upper-left 3×3 is not a rotation (|RᵀR − I| = {error:.2g}); it must be "
                    f"orthonormal with determinant +1 within {limits.CALIBRATION_ROTATION_TOLERANCE:g}"
                )
            offset_m = float(np.linalg.norm(T[:3, 3]))
            if offset_m > limits.CALIBRATION_MAX_OFFSET_M:
                raise ValueError(
                    f"T_flange_probe puts the probe tip {offset_m:.4g} m from the flange; at most "
                    f"{limits.CALIBRATION_MAX_OFFSET_M:g} m"
                )
        if self.ft_bias is not None:
            force_n, torque_nm = float(np.linalg.norm(self.ft_bias[:3])), float(np.linalg.norm(self.ft_bias[3:]))
            if force_n > limits.CALIBRATION_MAX_BIAS_FORCE_N or torque_nm > limits.CALIBRATION_MAX_BIAS_TORQUE_NM:
                raise ValueError(
                    f"ft_bias is {force_n:.4g} N and {torque_nm:.4g} N·m; a sensor offset is at most "
                    f"{limits.CALIBRATION_MAX_BIAS_FORCE_N:g} N and {limits.CALIBRATION_MAX_BIAS_TORQUE_NM:g} N·m"
                )
        return self


def check_address(address: str, networks: Sequence[ipaddress.IPv4Network | ipaddress.IPv6Network]) -> None:
    """An xArm controller's address: an IP address inside the private networks the deployment allows
    (``xarm_networks``). Host names are refused: what they resolve to can change after the check."""
    allowed = ", ".join(str(n) for n in networks) or "(none configured)"
    try:
        ip = ipaddress.ip_address(address)
    except ValueError:
        raise AddressNotAllowed(
            "address", address, f"give the controller's IP address (host names are not accepted); allowed: {allowed}"
        ) from None
    if not any(ip.version == net.version and ip in net for net in networks):
        raise AddressNotAllowed(
            "address", address, f"it lies outside the robot networks this site allows ({allowed}; xarm_networks)"
        )


def _address_rule(kind: RobotKind | None, address: str | None) -> None:
    if kind == RobotKind.xarm and not address:
        raise ValueError("an xarm robot needs its address (IP or host name of the controller box)")
    if kind == RobotKind.sim and address:
        raise ValueError(f"a sim robot has no address (got {address!r}); leave it empty")


class RobotCreate(Schema):
    name: Name64
    kind: RobotKind
    address: Address | None = None
    calibration: Calibration = Field(default_factory=Calibration)
    slicer_stream: SlicerStreamSettings | None = Field(None, description="3D Slicer stream; absent: off")

    @model_validator(mode="after")
    def _address(self) -> Self:
        _address_rule(self.kind, self.address)
        return self


class RobotUpdate(Schema):
    name: Name64 | None = None
    address: Address | None = None
    calibration: Calibration | None = None
    slicer_stream: SlicerStreamSettings | None = Field(
        None, description="3D Slicer stream, the whole setting (fields left out take their defaults); 409 while in use"
    )


RobotActivity = Literal["idle", "scanning", "teaching", "stopped"]


class StopLatch(PublicSchema):
    """Why the robot is stopped: the scan that ended aborted on it. Cleared only by a person's acknowledgement."""

    reason: str
    at: dt.datetime
    scan_id: int | None


class RobotAcknowledge(Schema):
    """A person confirms the robot and the patient were checked after a stop; nothing starts moving."""

    note: Text500 = ""


class RobotPublic(PublicSchema):
    id: int
    name: str
    kind: RobotKind
    address: str | None
    calibration: Calibration
    calibrations: CurrentCalibrations = Field(
        default_factory=CurrentCalibrations, description="summaries of the probe and camera calibrations in use"
    )
    slicer_stream: SlicerStreamSettings = Field(
        default_factory=SlicerStreamSettings, description="3D Slicer stream of the robot's scans (off by default)"
    )
    created_at: dt.datetime
    activity: RobotActivity = "idle"
    active_scan_id: int | None = None
    recording_session_id: int | None = None
    stop_latched: StopLatch | None = Field(
        None, description="set after a started scan ended aborted; nothing starts on the robot until acknowledged"
    )


class RobotStopResult(PublicSchema):
    robot_id: int
    stopped_scan_id: int | None
    stopped_session_id: int | None
    message: str
