from __future__ import annotations

import datetime as dt
from typing import Annotated, Self

from pydantic import Field, model_validator

from backend.schemas.common import Name64, PublicSchema, Schema, Text500
from backend.settings import HARD_FORCE_CEILING_N

BmiBound = Annotated[float, Field(ge=0, le=100, allow_inf_nan=False, description="[kg/m²]")]
ForceN = Annotated[float, Field(gt=0, le=HARD_FORCE_CEILING_N, allow_inf_nan=False, description="[N]")]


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
