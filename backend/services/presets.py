"""BMI-based force presets: ranges never overlap, forces stay within the configured safety ceiling."""

from __future__ import annotations

from sqlalchemy import func, select
from sqlalchemy.orm import Session

from backend.db.engine import serialize_writes
from backend.db.tables import ForcePreset, Scan, User
from backend.errors import Conflict, ForceAboveCeiling, InUse, InvalidInput, NotFound, PresetOverlap
from backend.schemas.common import Page
from backend.schemas.presets import PresetCreate, PresetPublic, PresetUpdate
from backend.services import audit
from controller.limits import PRESET_FORCE_N


def load(db: Session, preset_id: int) -> ForcePreset:
    preset = db.get(ForcePreset, preset_id)
    if preset is None:
        raise NotFound("force preset", preset_id)
    return preset


def check_force(force_n: float, ceiling_n: float, field: str = "target_force_n") -> None:
    """The clinical range (``controller.limits``, also checked by the schema) and the configured ceiling."""
    if force_n not in PRESET_FORCE_N:
        raise InvalidInput(field, force_n, f"scan and preset forces lie in {PRESET_FORCE_N.describe()}")
    if force_n > ceiling_n:
        raise ForceAboveCeiling(
            field,
            force_n,
            f"the configured safety ceiling is {ceiling_n:g} N (range {PRESET_FORCE_N.describe()}); use at most that",
        )


def _check_rules(db: Session, name: str, bmi_min: float, bmi_max: float, exclude_id: int | None) -> None:
    if bmi_min >= bmi_max:
        raise InvalidInput("bmi_min", bmi_min, f"it must be below bmi_max={bmi_max:g}")
    others = db.scalars(select(ForcePreset).where(ForcePreset.id != (exclude_id or 0))).all()
    for other in others:
        if other.name == name:
            raise Conflict(f"a preset named {name!r} already exists; choose another name")
        if bmi_min < other.bmi_max and other.bmi_min < bmi_max:  # half-open ranges [min, max)
            raise PresetOverlap(
                f"preset {name!r} covers BMI {bmi_min:g}–{bmi_max:g}, which overlaps {other.name!r} "
                f"({other.bmi_min:g}–{other.bmi_max:g}); BMI ranges must not overlap"
            )


def create(db: Session, body: PresetCreate, by: User, ceiling_n: float) -> PresetPublic:
    check_force(body.target_force_n, ceiling_n)
    serialize_writes(db, "force-presets")
    _check_rules(db, body.name, body.bmi_min, body.bmi_max, exclude_id=None)
    preset = ForcePreset(**body.model_dump())
    db.add(preset)
    db.flush()
    audit.record(db, by, "create", "preset", preset.id, body.model_dump())
    db.commit()
    return PresetPublic.model_validate(preset)


def update(db: Session, preset_id: int, body: PresetUpdate, by: User, ceiling_n: float) -> PresetPublic:
    changes = body.model_dump(exclude_unset=True, exclude_none=True)
    if "target_force_n" in changes:
        check_force(changes["target_force_n"], ceiling_n)
    serialize_writes(db, "force-presets")
    preset = load(db, preset_id)
    name = changes.get("name", preset.name)
    _check_rules(db, name, changes.get("bmi_min", preset.bmi_min), changes.get("bmi_max", preset.bmi_max), preset.id)
    for key, value in changes.items():
        setattr(preset, key, value)
    audit.record(db, by, "update", "preset", preset.id, changes)
    db.commit()
    return PresetPublic.model_validate(preset)


def delete(db: Session, preset_id: int, by: User) -> None:
    preset = load(db, preset_id)
    used = db.scalar(select(func.count()).select_from(Scan).where(Scan.preset_id == preset_id)) or 0
    if used:
        raise InUse(f"preset {preset.name!r} is used by {used} scan(s); edit it instead of deleting it")
    db.delete(preset)
    audit.record(db, by, "delete", "preset", preset_id, {"name": preset.name})
    db.commit()


def list_presets(db: Session, *, limit: int, offset: int) -> Page[PresetPublic]:
    total = db.scalar(select(func.count()).select_from(ForcePreset)) or 0
    rows = db.scalars(select(ForcePreset).order_by(ForcePreset.bmi_min).limit(limit).offset(offset))
    return Page(items=[PresetPublic.model_validate(p) for p in rows], total=total, limit=limit, offset=offset)


def for_bmi(db: Session, bmi: float) -> ForcePreset | None:
    return db.scalar(select(ForcePreset).where(ForcePreset.bmi_min <= bmi, ForcePreset.bmi_max > bmi))
