from __future__ import annotations

import datetime as dt
from typing import Annotated

from pydantic import Field

from backend.schemas.common import PublicSchema, Schema

Short = Annotated[str, Field(max_length=64)]
Uid = Annotated[str, Field(max_length=64, pattern=r"^$|^[0-2](\.(0|[1-9][0-9]*))*$")]


class StoredInstancePublic(PublicSchema):
    kind: str
    sop_class_uid: str
    sop_instance_uid: str
    stored_at: dt.datetime


class ExportJobPublic(PublicSchema):
    id: int
    scan_id: int
    target: str
    state: str  # pending | sending | sent | failed
    attempts: int
    next_attempt_at: dt.datetime | None
    last_error: str | None
    created_at: dt.datetime
    sent_at: dt.datetime | None
    stored: list[StoredInstancePublic] = Field(default_factory=list)


class WorklistEntryPublic(Schema):
    patient_id: Short
    patient_name: Annotated[str, Field(max_length=324)]
    birth_date: Annotated[str, Field(max_length=8)]
    sex: Annotated[str, Field(max_length=16)]
    height_m: Annotated[float, Field(gt=0, le=3)] | None
    weight_kg: Annotated[float, Field(gt=0, le=500)] | None
    accession_number: Annotated[str, Field(max_length=16)]
    study_instance_uid: Uid
    requested_procedure_id: Annotated[str, Field(max_length=16)]
    requested_procedure: Short
    scheduled_start: Annotated[str, Field(max_length=26)]
    scheduled_station_aet: Annotated[str, Field(max_length=16)]
    step_id: Annotated[str, Field(max_length=16)]


class WorklistSelection(Schema):
    """The entry a scan is started from, as the worklist gave it."""

    entry: WorklistEntryPublic


class WorklistPatient(Schema):
    patient_id: int
    created: bool
    accession_number: str
    study_instance_uid: str
    requested_procedure_id: str
