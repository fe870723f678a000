from __future__ import annotations

import datetime as dt
from typing import Annotated, Self

from pydantic import Field, model_validator

from backend.schemas.common import Name64, PublicSchema, Schema, Text500
from controller.limits import BMI_KG_M2, SCAN_FORCE_N

# The one definition of the clinical ranges (controller.limits), shared with the worker's scan plan and the CLI.
BmiBound = Annotated[
    float,
    Field(ge=BMI_KG_M2.low, le=BMI_KG_M2.high, allow_inf_nan=False, description=f"[kg/m²] {BMI_KG_M2.describe()}"),
]
ForceN = Annotated[
    float,
    Field(
        ge=SCAN_FORCE_N.low,
        le=SCAN_FORCE_N.high,
        allow_inf_nan=False,
        description=f"[N] {SCAN_FORCE_N.describe()} (and at most the configured ceiling)",
    ),
]


class PresetCreate(Schema):
    name: Name64
    bmi_min: BmiBound
    bmi_max: BmiBound
    target_force_n: ForceN
    description: Text500 = ""

    @model_validator(mode="after")
    def _ordered(self) -> Self:
        if self.bmi_min >= self.bmi_max:
            raise ValueError(f"bmi_min={self.bmi_min:g} must be below bmi_max={self.bmi_max:g}")
        return self


class PresetUpdate(Schema):
    name: Name64 | None = None
    bmi_min: BmiBound | None = None
    bmi_max: BmiBound | None = None
    target_force_n: ForceN | None = None
    description: Text500 | None = None


class PresetPublic(PublicSchema):
    id: int
    name: str
    bmi_min: float  # inclusive
    bmi_max: float  # exclusive
    target_force_n: float
    description: str
    created_at: dt.datetime
    updated_at: dt.datetime
