from __future__ import annotations

import datetime as dt
from typing import Annotated, Literal, Self

from pydantic import Field, StringConstraints, model_validator

from backend.db.tables import RobotKind
from backend.schemas.common import Finite, Name64, PublicSchema, Schema, Text500

Address = Annotated[str, StringConstraints(pattern=r"^[A-Za-z0-9]([A-Za-z0-9.-]{0,252}[A-Za-z0-9])?$")]
Row4 = Annotated[list[Finite], Field(min_length=4, max_length=4)]


class Calibration(Schema):
    """What was measured on this arm; absent fields fall back to the robot model's nominal values."""

    T_flange_probe: Annotated[list[Row4], Field(min_length=4, max_length=4)] | None = Field(
        None, description="4×4 homogeneous transform flange → probe tip [m]"
    )
    ft_bias: Annotated[list[Finite], Field(min_length=6, max_length=6)] | None = Field(
        None, description="F/T sensor offset (6,) [N, N·m]"
    )
    probe_mass_kg: Annotated[float, Field(gt=0, le=5, allow_inf_nan=False)] | None = None
    notes: Text500 = ""

    @model_validator(mode="after")
    def _homogeneous(self) -> Self:
        if self.T_flange_probe is not None and self.T_flange_probe[3] != [0.0, 0.0, 0.0, 1.0]:
            raise ValueError(f"T_flange_probe's last row must be [0, 0, 0, 1], got {self.T_flange_probe[3]}")
        return self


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

    @model_validator(mode="after")
    def _address(self) -> Self:
        _address_rule(self.kind, self.address)
        return self


class RobotUpdate(Schema):
    name: Name64 | None = None
    address: Address | None = None
    calibration: Calibration | None = None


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
