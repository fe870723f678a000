"""The phantom spec, schema ``sonospine.phantom/1``: a validated pydantic model.

Example (``EXAMPLE_SPEC``: what ``sonospine phantom example`` prints, and the phantom most model tests image)::

    {"schema": "sonospine.phantom/1", "name": "right-thoracic-30",
     "levels": {"from": "T1", "to": "L5"},
     "curves": [{"upper": "T5", "lower": "T12", "cobb_deg": 30.0}],
     "tissue_depth_mm": 20.0, "bmi": 21.0, "seed": 7}

Required: ``schema``, ``name``, ``levels``, ``curves`` (may be ``[]``), ``tissue_depth_mm``, ``bmi``, ``seed``.
Optional, with defaults:

- ``kyphosis_deg`` = 30 (T12→T2 sagittal angle; prone patients flatten it somewhat),
- ``lordosis_deg`` = 35 (L5→L1),
- ``vertebra_scale`` = 1.0 (multiplies every length of every vertebra; 0.7–1.3),
- per curve ``apex_rotation_deg`` = 0.2·|cobb_deg| (axial rotation of the apical vertebra; bodies turn to the
  convex side, the spinous processes to the concave side, as in Nash–Moe grades I–II).

- ``ribs`` = null (``{}``: a pair on every thoracic level of the phantom; ``{"from": "T3", "to": "T10"}`` narrows
  them; lumbar levels are refused), ``pelvis`` = false (true: sacrum and iliac crests when the levels reach L5) —
  off by default until the curvature measurement copes with them (see the field's comment),
- ``breathing`` = ``{}`` (on: ``amplitude_mm`` 0–20 peak to peak, ``rate_per_min`` 1–60, ``phase_deg`` 0–360;
  each value left out is drawn from ``seed`` in 2–6 mm, 12–20 /min; ``null`` = a patient who does not breathe),
- ``sway`` = null (``{"amplitude_mm": 0–30, "period_s": 2–600}``),
- ``sudden_movement`` = null (``{"at_s": >= 0, "amplitude_mm": -30–30 (+ towards the probe), "duration_s":
  0–10}``).

Specs written before these fields existed load unchanged (and get the defaults).
``cobb_deg`` is signed: positive = convex to the patient's right. Curves may share an end vertebra (double
curves) but may not overlap otherwise. Every error raised by :func:`parse_spec` is a
:class:`models.errors.SpecError` that names the field, the value and what is allowed.
"""

from __future__ import annotations

import itertools
import json
import typing
from pathlib import Path
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from models.errors import SpecError
from models.phantom.anatomy import LEVEL_NAMES, THORACIC

SPEC_SCHEMA = "sonospine.phantom/1"
EXAMPLE_SPEC: dict[str, Any] = {
    "schema": "sonospine.phantom/1",
    "name": "right-thoracic-30",
    "levels": {"from": "T1", "to": "L5"},
    "curves": [{"upper": "T5", "lower": "T12", "cobb_deg": 30.0}],
    "tissue_depth_mm": 20.0,
    "bmi": 21.0,
    "seed": 7,
}
_BOUND_ERRORS = {"greater_than", "greater_than_equal", "less_than", "less_than_equal"}
_ALLOWED_LEVELS = f"{LEVEL_NAMES[0]}..{LEVEL_NAMES[11]}, {LEVEL_NAMES[12]}..{LEVEL_NAMES[-1]}"


def _check_level(value: str) -> str:
    if value not in LEVEL_NAMES:
        raise ValueError(f"unknown level {value!r}; allowed: {_ALLOWED_LEVELS}")
    return value


class LevelRange(BaseModel):
    """The scanned stretch of spine, cranial end ``from`` to caudal end ``to`` (inclusive)."""

    model_config = ConfigDict(extra="forbid", populate_by_name=True, frozen=True)
    from_: str = Field(alias="from")
    to: str

    _level_from = field_validator("from_")(_check_level)
    _level_to = field_validator("to")(_check_level)

    @model_validator(mode="after")
    def _cranial_first(self) -> LevelRange:
        if LEVEL_NAMES.index(self.from_) >= LEVEL_NAMES.index(self.to):
            raise ValueError(f"'from' ({self.from_}) must be cranial to 'to' ({self.to}), e.g. from T1 to L5")
        return self

    @property
    def names(self) -> tuple[str, ...]:
        return LEVEL_NAMES[LEVEL_NAMES.index(self.from_) : LEVEL_NAMES.index(self.to) + 1]


class CurveSpec(BaseModel):
    """One lateral curve between two end vertebrae; ``cobb_deg`` > 0 is convex to the patient's right."""

    model_config = ConfigDict(extra="forbid", frozen=True)
    upper: str
    lower: str
    cobb_deg: float = Field(ge=-90.0, le=90.0)
    apex_rotation_deg: float | None = Field(default=None, ge=0.0, le=45.0)

    _level_upper = field_validator("upper")(_check_level)
    _level_lower = field_validator("lower")(_check_level)

    @model_validator(mode="after")
    def _upper_above_lower(self) -> CurveSpec:
        if LEVEL_NAMES.index(self.upper) >= LEVEL_NAMES.index(self.lower):
            raise ValueError(
                f"'upper' ({self.upper}) must be cranial to 'lower' ({self.lower}); e.g. upper T5, lower T12"
            )
        return self

    @property
    def rotation_deg(self) -> float:
        """Apical axial rotation magnitude [deg] (the default is 0.2·|Cobb|)."""
        return 0.2 * abs(self.cobb_deg) if self.apex_rotation_deg is None else self.apex_rotation_deg


class RibsSpec(BaseModel):
    """Which thoracic levels carry a rib pair; a missing end means the phantom's first/last thoracic level."""

    model_config = ConfigDict(extra="forbid", populate_by_name=True, frozen=True)
    from_: str | None = Field(default=None, alias="from")
    to: str | None = None

    @field_validator("from_", "to")
    @classmethod
    def _thoracic(cls, value: str | None) -> str | None:
        if value is None:
            return value
        _check_level(value)
        if value not in THORACIC:
            raise ValueError(f"ribs attach to thoracic levels only; allowed: {THORACIC[0]}..{THORACIC[-1]}")
        return value


class BreathingSpec(BaseModel):
    """Respiration; a missing value is drawn from the phantom's seed (amplitude 2–6 mm, 12–20 breaths/min)."""

    model_config = ConfigDict(extra="forbid", frozen=True)
    amplitude_mm: float | None = Field(default=None, ge=0.0, le=20.0)  # peak-to-peak rise of the back
    rate_per_min: float | None = Field(default=None, ge=1.0, le=60.0)
    phase_deg: float | None = Field(default=None, ge=0.0, lt=360.0)


class SwaySpec(BaseModel):
    """A slow lateral sway of the trunk."""

    model_config = ConfigDict(extra="forbid", frozen=True)
    amplitude_mm: float = Field(ge=0.0, le=30.0)
    period_s: float = Field(ge=2.0, le=600.0)


class SuddenMovementSpec(BaseModel):
    """One sudden posterior shift (+ towards the probe), e.g. 8 mm in 0.4 s."""

    model_config = ConfigDict(extra="forbid", frozen=True)
    at_s: float = Field(ge=0.0)
    amplitude_mm: float = Field(ge=-30.0, le=30.0)
    duration_s: float = Field(gt=0.0, le=10.0)


class PhantomSpec(BaseModel):
    """A validated ``sonospine.phantom/1`` document; see the module docstring for fields and defaults."""

    model_config = ConfigDict(extra="forbid", populate_by_name=True, frozen=True)
    schema_: Literal["sonospine.phantom/1"] = Field(alias="schema")
    name: str = Field(min_length=1, max_length=120)
    levels: LevelRange
    curves: list[CurveSpec]
    tissue_depth_mm: float = Field(ge=5.0, le=80.0)
    bmi: float = Field(ge=12.0, le=60.0)
    seed: int = Field(ge=0)
    kyphosis_deg: float = Field(default=30.0, ge=-20.0, le=90.0)
    lordosis_deg: float = Field(default=35.0, ge=-20.0, le=90.0)
    vertebra_scale: float = Field(default=1.0, ge=0.7, le=1.3)
    # Off by default for now: with them the coronal curvature measurement misses its accuracy bounds
    # (tests/models/curvature/test_accuracy.py); turn them on per spec (``"ribs": {}, "pelvis": true``).
    ribs: RibsSpec | None = None
    pelvis: bool = False
    breathing: BreathingSpec | None = Field(default_factory=BreathingSpec)
    sway: SwaySpec | None = None
    sudden_movement: SuddenMovementSpec | None = None

    @model_validator(mode="after")
    def _curves_inside_and_apart(self) -> PhantomSpec:
        first, last = LEVEL_NAMES.index(self.levels.from_), LEVEL_NAMES.index(self.levels.to)
        spans = []
        for i, curve in enumerate(self.curves):
            up, low = LEVEL_NAMES.index(curve.upper), LEVEL_NAMES.index(curve.lower)
            if up < first or low > last:
                raise ValueError(
                    f"curves[{i}] ({curve.upper}–{curve.lower}) lies outside levels "
                    f"{self.levels.from_}–{self.levels.to}; curves must be inside the scanned levels"
                )
            spans.append((up, low, i))
        spans.sort()
        for (up_a, low_a, i), (up_b, low_b, j) in itertools.pairwise(spans):
            if up_b < low_a:  # sharing one end vertebra (up_b == low_a) is a double curve, allowed
                raise ValueError(
                    f"curves[{i}] ({LEVEL_NAMES[up_a]}–{LEVEL_NAMES[low_a]}) and curves[{j}] "
                    f"({LEVEL_NAMES[up_b]}–{LEVEL_NAMES[low_b]}) overlap; curves may share at most one end vertebra"
                )
        return self

    @model_validator(mode="after")
    def _ribs_inside(self) -> PhantomSpec:
        if self.ribs is None:
            return self
        first, last = LEVEL_NAMES.index(self.levels.from_), LEVEL_NAMES.index(self.levels.to)
        for name, value in (("from", self.ribs.from_), ("to", self.ribs.to)):
            if value is not None and not first <= LEVEL_NAMES.index(value) <= last:
                raise ValueError(
                    f"ribs.{name} ({value}) lies outside levels {self.levels.from_}–{self.levels.to}; "
                    "ribs must be on the phantom's thoracic levels"
                )
        if self.ribs.from_ and self.ribs.to and LEVEL_NAMES.index(self.ribs.from_) > LEVEL_NAMES.index(self.ribs.to):
            raise ValueError(f"ribs.from ({self.ribs.from_}) must be cranial to ribs.to ({self.ribs.to})")
        return self

    @property
    def rib_levels(self) -> tuple[str, ...]:
        """The levels that carry ribs (the phantom's thoracic levels unless ``ribs`` narrows or removes them)."""
        if self.ribs is None:
            return ()
        thoracic = [n for n in self.levels.names if n in THORACIC]
        if not thoracic:
            return ()
        lo = LEVEL_NAMES.index(self.ribs.from_ or thoracic[0])
        hi = LEVEL_NAMES.index(self.ribs.to or thoracic[-1])
        return tuple(n for n in thoracic if lo <= LEVEL_NAMES.index(n) <= hi)

    def to_json_dict(self) -> dict[str, Any]:
        """The spec as a JSON-ready dict with the public field names (``schema``, ``from``)."""
        return self.model_dump(by_alias=True, mode="json")


def _field_path(loc: tuple[int | str, ...]) -> str:
    path = ""
    for part in loc:
        if isinstance(part, int):
            path += f"[{part}]"
        else:
            name = {"from_": "from", "schema_": "schema"}.get(part, part)
            path += f".{name}" if path else name
    return path or "(document)"


def _model_in(annotation: Any) -> type[BaseModel] | None:
    """The pydantic model inside an annotation such as ``X``, ``X | None`` or ``list[X]``."""
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return annotation
    for arg in typing.get_args(annotation):
        found = _model_in(arg)
        if found is not None:
            return found
    return None


def _allowed_range(loc: tuple[int | str, ...]) -> str | None:
    """'allowed: lo <= x <= hi' for the numeric field at ``loc``, from its declared bounds."""
    model: type[BaseModel] | None = PhantomSpec
    info = None
    for part in loc:
        if isinstance(part, int):
            continue
        if model is None or part not in model.model_fields:
            return None
        info = model.model_fields[part]
        model = _model_in(info.annotation)
    if info is None:
        return None
    lo = hi = ""
    for bound in info.metadata:
        for attr, op in (("ge", "<="), ("gt", "<")):
            if getattr(bound, attr, None) is not None:
                lo = f"{getattr(bound, attr):g} {op} "
        for attr, op in (("le", "<="), ("lt", "<")):
            if getattr(bound, attr, None) is not None:
                hi = f" {op} {getattr(bound, attr):g}"
    return f"allowed: {lo}{loc[-1]}{hi}" if lo or hi else None


def parse_spec(document: dict[str, Any]) -> PhantomSpec:
    """Validate a phantom spec given as a dict; raise :class:`SpecError` naming every bad field."""
    if not isinstance(document, dict):
        raise SpecError(f"phantom spec must be a JSON object, got {type(document).__name__}")
    try:
        return PhantomSpec.model_validate(document)
    except ValidationError as exc:
        problems = []
        for err in exc.errors():
            field = _field_path(tuple(err["loc"]))
            message = err["msg"].removeprefix("Value error, ")
            if field == "(document)" and message.startswith("curves["):
                field = "curves"
            elif field == "(document)" and message.startswith("ribs."):
                field = "ribs"
            if err["type"] == "missing":
                message = "required field is missing"
            elif err["type"] == "literal_error":
                message = f"got {err.get('input')!r}; allowed: '{SPEC_SCHEMA}'"
            elif isinstance(err.get("input"), str | int | float):
                message = f"{message} (got {err['input']!r})"
                allowed = _allowed_range(tuple(err["loc"])) if err["type"] in _BOUND_ERRORS else None
                if allowed:
                    message = f"{message}; {allowed}"
            problems.append(f"'{field}': {message}")
        raise SpecError("phantom spec is invalid: " + "; ".join(problems)) from None


def load_spec(path: Path) -> PhantomSpec:
    """Read and validate a spec file; a file that is not JSON is a :class:`SpecError` too."""
    try:
        document = json.loads(Path(path).read_text())
    except json.JSONDecodeError as exc:
        raise SpecError(f"phantom spec {path} is not valid JSON: {exc}") from None
    return parse_spec(document)
