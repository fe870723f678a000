from __future__ import annotations

import datetime as dt
from typing import Annotated, Self

from pydantic import Field, model_validator

from backend.db.tables import GainModelState, SessionState, SubjectKind
from backend.schemas.common import Id, Name128, PublicSchema, Schema, Text1000


class SessionCreate(Schema):
    """A teach session: the robot goes into teach mode; demonstrations recorded on it are added to the session."""

    robot_id: Id
    subject_kind: SubjectKind
    phantom_name: Name128 | None = None
    patient_id: Id | None = None
    notes: Text1000 = ""

    @model_validator(mode="after")
    def _subject(self) -> Self:
        if self.subject_kind == SubjectKind.phantom and (not self.phantom_name or self.patient_id is not None):
            raise ValueError("a phantom session needs phantom_name and no patient_id")
        if self.subject_kind == SubjectKind.patient and (self.patient_id is None or self.phantom_name):
            raise ValueError("a patient session needs patient_id and no phantom_name")
        return self


class SessionPublic(PublicSchema):
    id: int
    robot_id: int
    technician_id: int
    subject_kind: SubjectKind
    phantom_name: str | None
    patient_id: int | None
    state: SessionState
    notes: str
    started_at: dt.datetime
    stopped_at: dt.datetime | None
    demonstrations: int = 0


class DemonstrationPublic(PublicSchema):
    id: int
    session_id: int
    seq: int
    format: str
    sha256: str
    size_bytes: int
    samples: int
    duration_s: float
    created_at: dt.datetime


class SimulateDemonstrations(Schema):
    """Record demonstrations in simulation with the simulated expert (``controller.impedance.expert``)."""

    count: Annotated[int, Field(ge=1, le=20)] = 5
    seed: Annotated[int, Field(ge=0, le=2**31 - 1)] = 0


class GainModelFit(Schema):
    name: Name128
    session_id: Id
    demonstration_ids: Annotated[list[Id], Field(min_length=1, max_length=100)]
    components: Annotated[int, Field(ge=1, le=12)] = 4

    @model_validator(mode="after")
    def _distinct(self) -> Self:
        if len(set(self.demonstration_ids)) != len(self.demonstration_ids):
            raise ValueError(f"demonstration_ids repeat: {self.demonstration_ids}; give each once")
        return self


class GainModelPublic(PublicSchema):
    id: int
    name: str
    session_id: int | None
    demonstration_ids: list[int]
    components: int
    state: GainModelState
    progress: float
    error: str | None
    statistics: dict[str, object]
    gains_sha256: str | None
    created_by_id: int
    created_at: dt.datetime
    approved_by_id: int | None
    approved_at: dt.datetime | None
    approved: bool = False
