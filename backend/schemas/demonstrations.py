from __future__ import annotations

import datetime as dt
from typing import Annotated, Literal, Self

import numpy as np
from pydantic import Field, StrictBool, StringConstraints, model_validator

from backend.db.tables import GainModelState, SessionState, SubjectKind
from backend.schemas.common import Finite, Id, Name128, PublicSchema, Schema, Text1000
from controller import limits


class SessionCreate(Schema):
    """A teach session: the robot goes into teach mode; demonstrations recorded on it are added to the session.

    A session on a patient names the patient by two identifiers, as at the bedside: ``patient_id`` and the MRN
    (from the patient's wristband or the clinician). Technicians see no patient records, so a wrong pair and an
    unknown id get the same answer: the request tells nothing about which patients exist."""

    robot_id: Id
    subject_kind: SubjectKind
    phantom_name: Name128 | None = None
    patient_id: Id | None = None
    patient_mrn: Annotated[str, StringConstraints(min_length=1, max_length=64)] | None = None
    notes: Text1000 = ""

    @model_validator(mode="after")
    def _subject(self) -> Self:
        if self.subject_kind == SubjectKind.phantom and (
            not self.phantom_name or self.patient_id is not None or self.patient_mrn is not None
        ):
            raise ValueError("a phantom session needs phantom_name and no patient_id or patient_mrn")
        if self.subject_kind == SubjectKind.patient and (
            self.patient_id is None or self.patient_mrn is None or self.phantom_name
        ):
            raise ValueError("a patient session needs patient_id and patient_mrn (two identifiers), no phantom_name")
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


# --- a demonstration document (sonospine.demo/1), bounded to what a person guiding the arm can record ---------

Short = Annotated[str, StringConstraints(max_length=128)]
Vec3 = Annotated[list[Finite], Field(min_length=3, max_length=3)]
Vec6 = Annotated[list[Finite], Field(min_length=6, max_length=6)]
Mat3 = Annotated[list[Vec3], Field(min_length=3, max_length=3)]


_N = Field(min_length=2, max_length=limits.DEMO_MAX_SAMPLES)  # samples per demonstration
Times = Annotated[list[Finite], _N]
Vec3s = Annotated[list[Vec3], _N]
Mat3s = Annotated[list[Mat3], _N]
Vec6s = Annotated[list[Vec6], _N]


class DemoFrames(Schema):
    world: Short = "world"
    probe: Short = "probe"


class DemoProvenance(Schema):
    source: Short = ""
    robot: Short = ""
    phantom: Short = ""
    operator: Short = ""
    seed: Annotated[int, Field(ge=0, le=2**31 - 1)] | None = None
    created_utc: Annotated[str, StringConstraints(max_length=64)] = ""
    notes: Text1000 = ""


class DemoSamples(Schema):
    time_s: Times
    p_world_probe_m: Vec3s
    R_world_probe: Mat3s
    v_world_probe_m_s: Vec3s
    w_world_probe_rad_s: Vec3s
    wrench_world: Vec6s


def _first_over(values: np.ndarray, limit: float) -> int | None:
    over = np.flatnonzero(values > limit)
    return int(over[0]) if over.size else None


class DemonstrationDocument(Schema):
    """One demonstration in the recorder's format, ``sonospine.demo/1`` (``controller.impedance.demonstration``),
    within physical bounds (``controller.limits``): force below the safety stop, the probe within the arm's reach
    at hand-guiding speeds, one sweep of at most 300 s (6,001 samples at 20 Hz)."""

    schema_: Literal["sonospine.demo/1"] = Field(alias="schema")
    id: Annotated[str, StringConstraints(min_length=1, max_length=128)]
    sample_rate_hz: Finite
    frames: DemoFrames
    provenance: DemoProvenance
    samples: DemoSamples

    @model_validator(mode="after")
    def _physical(self) -> Self:
        s = self.samples
        n = len(s.time_s)
        for name in ("p_world_probe_m", "R_world_probe", "v_world_probe_m_s", "w_world_probe_rad_s", "wrench_world"):
            if len(getattr(s, name)) != n:
                raise ValueError(f"samples.{name} has {len(getattr(s, name))} samples; time_s has {n}")
        duration_s = s.time_s[-1] - s.time_s[0]
        if duration_s > limits.DEMO_MAX_DURATION_S:
            raise ValueError(
                f"samples.time_s spans {duration_s:.1f} s; a demonstration lasts at most "
                f"{limits.DEMO_MAX_DURATION_S:g} s"
            )
        wrench = np.asarray(s.wrench_world)
        checks = (
            (
                "p_world_probe_m",
                "|p| (distance from the robot base)",
                np.asarray(s.p_world_probe_m),
                limits.DEMO_MAX_REACH_M,
                "m",
            ),
            (
                "v_world_probe_m_s",
                "|v| (probe speed)",
                np.asarray(s.v_world_probe_m_s),
                limits.DEMO_MAX_SPEED_M_S,
                "m/s",
            ),
            (
                "w_world_probe_rad_s",
                "|ω| (probe angular speed)",
                np.asarray(s.w_world_probe_rad_s),
                limits.DEMO_MAX_ANGULAR_SPEED_RAD_S,
                "rad/s",
            ),
            ("wrench_world", "|f| (contact force)", wrench[:, :3], limits.DEMO_MAX_FORCE_N, "N"),
            ("wrench_world", "|τ| (contact torque)", wrench[:, 3:], limits.DEMO_MAX_TORQUE_NM, "N·m"),
        )
        for field, what, values, limit, unit in checks:
            norms = np.linalg.norm(values, axis=1)
            first = _first_over(norms, limit)
            if first is not None:
                raise ValueError(
                    f"samples.{field}: {what} is {norms[first]:.4g} {unit} at sample {first}; "
                    f"a demonstration stays within {limit:g} {unit}"
                )
        return self

    def document(self) -> dict[str, object]:
        """The JSON document, as the recorder writes it."""
        return self.model_dump(by_alias=True)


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


class GainModelApproval(Schema):
    """Approving a model lets it drive the probe on patients: the approver confirms it explicitly, and must be
    another person than the one who fitted it (the service checks that, and the model's speed)."""

    confirm: StrictBool

    @model_validator(mode="after")
    def _confirmed(self) -> Self:
        if self.confirm is not True:
            raise ValueError(
                f"confirm={self.confirm}; approving a gain model needs confirm=true (the approver has reviewed the fit)"
            )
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
