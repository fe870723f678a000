from __future__ import annotations

import datetime as dt
from typing import Annotated, Any, Self

from pydantic import Field, model_validator

from backend.db.tables import ForceSource, ScanEventKind, ScanState
from backend.schemas.common import Id, PublicSchema, Schema, Text500
from backend.schemas.depth_snapshots import RegionMarks
from backend.schemas.presets import ForceN


class ScanCreate(Schema):
    """A scan to run: the force comes from ``preset_id``, or is given as ``target_force_n`` (which wins)."""

    patient_id: Id
    robot_id: Id
    preset_id: Id | None = None
    target_force_n: ForceN | None = None
    gain_model_id: Id | None = None
    # the order the scan fulfils, from the archive's worklist (GET /modality-worklist, POST /modality-worklist/patient)
    accession_number: Annotated[str, Field(max_length=16)] | None = None
    requested_procedure_id: Annotated[str, Field(max_length=16)] | None = None
    study_instance_uid: Annotated[str, Field(max_length=64, pattern=r"^[0-2](\.(0|[1-9][0-9]*))*$")] | None = None
    # where the sweep starts and ends, clicked on a depth snapshot of this robot; without: the simulated technician
    region_marks: RegionMarks | None = None

    @model_validator(mode="after")
    def _force_given(self) -> Self:
        if self.preset_id is None and self.target_force_n is None:
            raise ValueError("give preset_id (force from the BMI preset) or target_force_n (explicit force in N)")
        return self


class ScanEventPublic(PublicSchema):
    at: dt.datetime
    kind: ScanEventKind
    state: str | None
    time_s: float | None
    message: str
    data: dict[str, Any]


class ScanArtifactPublic(PublicSchema):
    name: str
    media_type: str
    size_bytes: int
    sha256: str
    complete: bool
    created_at: dt.datetime


class ScanSummary(PublicSchema):
    id: int
    patient_id: int
    robot_id: int
    preset_id: int | None
    gain_model_id: int | None
    target_force_n: float
    force_source: ForceSource
    job: str
    state: ScanState
    abort_reason: str | None
    max_cobb_estimate_deg: float | None
    created_by_id: int
    created_at: dt.datetime
    started_at: dt.datetime | None
    ended_at: dt.datetime | None
    accession_number: str | None = None
    requested_procedure_id: str | None = None
    study_instance_uid: str | None = None


class ScanPublic(ScanSummary):
    report: dict[str, Any] | None
    events: list[ScanEventPublic]
    artifacts: list[ScanArtifactPublic]


class ScanCommand(Schema):
    reason: Text500 | None = None
