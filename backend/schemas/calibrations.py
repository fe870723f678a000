"""A robot's stored calibrations: one version of the history, and the summary of the current one a robot shows.

The body of a submission is the ``sonospine.calibration/1`` document itself (as ``sonospine calibrate`` writes it);
the controller's ``parse_calibration`` is the one judge of it (``backend.services.calibrations``).
"""

from __future__ import annotations

import datetime as dt
import math
from typing import Any

from pydantic import Field

from backend.db.tables import CalibrationKind
from backend.schemas.common import PublicSchema

CALIBRATION_DOCUMENT_EXAMPLE: dict[str, Any] = {
    "schema": "sonospine.calibration/1",
    "kind": "probe",
    "robot": "sim-1",
    "probe": "L12-5",
    "spacing_lateral_mm": 0.125,
    "spacing_axial_mm": 0.125,
    "lag_s": 0.08,
    "method": "wiggle over L4",
    "created_at": "2026-12-21T10:00:00+00:00",
}


class CalibrationSummary(PublicSchema):
    """The key values of one calibration document, for a list or a robot's card."""

    kind: CalibrationKind
    version: int
    method: str
    measured_at: str = Field(description="when the procedure ran (the document's created_at, ISO 8601)")
    device: str = Field(description="the probe or the camera it calibrates")
    lag_ms: float | None = Field(None, description="probe: image timestamp lag [ms]")
    spacing_lateral_mm: float | None = Field(None, description="probe: lateral pixel spacing [mm/px]")
    spacing_axial_mm: float | None = Field(None, description="probe: axial pixel spacing [mm/px]")
    translation_m: list[float] | None = Field(None, description="camera: T_robot_camera's translation (3,) [m]")
    residual_mm: float | None = Field(None, description="camera: RMS of the calibration's point fit [mm]")

    @classmethod
    def of(cls, document: dict[str, Any]) -> CalibrationSummary:
        """The summary of a stored document (one the service has validated and normalized)."""
        kind = CalibrationKind(document["kind"])
        common = {
            "kind": kind,
            "version": document["version"],
            "method": document["method"],
            "measured_at": document["created_at"],
        }
        if kind == CalibrationKind.probe:
            return cls(
                **common,
                device=document["probe"],
                lag_ms=round(1e3 * document["lag_s"], 3),
                spacing_lateral_mm=document["spacing_lateral_mm"],
                spacing_axial_mm=document["spacing_axial_mm"],
            )
        residual = document.get("residual_mm")
        return cls(
            **common,
            device=document["camera"],
            translation_m=[float(row[3]) for row in document["T_robot_camera"][:3]],
            residual_mm=residual if residual is not None and math.isfinite(residual) else None,
        )


class CurrentCalibrations(PublicSchema):
    """The version of each kind the robot's scans use now; None while none was submitted (nominal values)."""

    probe: CalibrationSummary | None = None
    camera: CalibrationSummary | None = None


class RobotCalibrationPublic(PublicSchema):
    """One version of a robot's calibration history."""

    id: int
    robot_id: int
    kind: CalibrationKind
    version: int
    created_at: dt.datetime = Field(description="when it was submitted")
    created_by: str | None = Field(None, description="who submitted it (None: the account no longer exists)")
    summary: CalibrationSummary
    document: dict[str, Any]
