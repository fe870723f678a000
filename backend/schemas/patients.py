from __future__ import annotations

import datetime as dt
from typing import Annotated, Self

from pydantic import Field, StringConstraints, model_validator

from backend.db.tables import Sex
from backend.schemas.common import Name128, PublicSchema, Schema
from backend.schemas.presets import PresetPublic
from controller.limits import BMI_RANGE

# Physiological limits: outside these the numbers are a typing error, not a patient. (BMI: controller.limits.)
HEIGHT_CM = (40.0, 250.0)
WEIGHT_KG = (2.0, 400.0)
EARLIEST_BIRTH = dt.date(1900, 1, 1)

Mrn = Annotated[str, StringConstraints(pattern=r"^[A-Za-z0-9][A-Za-z0-9._/-]{0,63}$")]
HeightCm = Annotated[float, Field(gt=0, allow_inf_nan=False, description="[cm]")]
WeightKg = Annotated[float, Field(gt=0, allow_inf_nan=False, description="[kg]")]


def bmi(height_cm: float, weight_kg: float) -> float:
    return weight_kg / (height_cm / 100.0) ** 2


def physiology_problem(height_cm: float, weight_kg: float, birth_date: dt.date) -> str | None:
    """Why these demographics can't be a patient's, or None when they can."""
    if not HEIGHT_CM[0] <= height_cm <= HEIGHT_CM[1]:
        return f"height_cm={height_cm:g} is outside {HEIGHT_CM[0]:g}–{HEIGHT_CM[1]:g} cm"
    if not WEIGHT_KG[0] <= weight_kg <= WEIGHT_KG[1]:
        return f"weight_kg={weight_kg:g} is outside {WEIGHT_KG[0]:g}–{WEIGHT_KG[1]:g} kg"
    value = bmi(height_cm, weight_kg)
    if not BMI_RANGE[0] <= value <= BMI_RANGE[1]:
        return (
            f"height {height_cm:g} cm and weight {weight_kg:g} kg give BMI {value:.1f}, outside the physiological "
            f"range {BMI_RANGE[0]:g}–{BMI_RANGE[1]:g} kg/m²; check both numbers"
        )
    today = dt.datetime.now(dt.UTC).date()
    if not EARLIEST_BIRTH <= birth_date <= today:
        return f"birth_date={birth_date.isoformat()} must lie between {EARLIEST_BIRTH.isoformat()} and today"
    return None


class PatientCreate(Schema):
    mrn: Mrn
    family_name: Name128
    given_name: Name128
    birth_date: dt.date
    sex: Sex
    height_cm: HeightCm
    weight_kg: WeightKg

    @model_validator(mode="after")
    def _physiological(self) -> Self:
        problem = physiology_problem(self.height_cm, self.weight_kg, self.birth_date)
        if problem:
            raise ValueError(problem)
        return self


class PatientUpdate(Schema):
    family_name: Name128 | None = None
    given_name: Name128 | None = None
    birth_date: dt.date | None = None
    sex: Sex | None = None
    height_cm: HeightCm | None = None
    weight_kg: WeightKg | None = None


class PatientPublic(PublicSchema):
    id: int
    mrn: str
    family_name: str
    given_name: str
    birth_date: dt.date
    sex: Sex
    height_cm: float
    weight_kg: float
    bmi: float  # [kg/m²], derived
    created_at: dt.datetime
    updated_at: dt.datetime


class ForceProposal(PublicSchema):
    """The force a scan of this patient would use by default, and why."""

    patient_id: int
    bmi: float
    preset: PresetPublic | None
    target_force_n: float | None
    ceiling_n: float
    reason: str
