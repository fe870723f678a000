"""Which force a scan of a patient would use by default: the preset whose BMI range covers the patient's BMI."""

from __future__ import annotations

from sqlalchemy.orm import Session

from backend.db.tables import User
from backend.schemas.patients import ForceProposal
from backend.schemas.presets import PresetPublic
from backend.services import audit, patients, presets


def propose(db: Session, patient_id: int, by: User, *, ceiling_n: float) -> ForceProposal:
    patient = patients.load(db, patient_id)
    bmi = patient.bmi
    preset = presets.for_bmi(db, bmi)
    audit.record_read(db, by, "patient", patient_id, view="force-proposal")
    if preset is None:
        return ForceProposal(
            patient_id=patient_id,
            bmi=bmi,
            preset=None,
            target_force_n=None,
            ceiling_n=ceiling_n,
            reason=f"no preset covers BMI {bmi:.1f}; give the force explicitly (at most {ceiling_n:g} N)",
        )
    force_n = min(preset.target_force_n, ceiling_n)
    capped = " (capped at the safety ceiling)" if force_n < preset.target_force_n else ""
    return ForceProposal(
        patient_id=patient_id,
        bmi=bmi,
        preset=PresetPublic.model_validate(preset),
        target_force_n=force_n,
        ceiling_n=ceiling_n,
        reason=f"BMI {bmi:.1f} lies in preset {preset.name!r} ({preset.bmi_min:g}–{preset.bmi_max:g}): "
        f"{force_n:g} N{capped}",
    )
