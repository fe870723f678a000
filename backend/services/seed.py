"""``sonospine serve --demo``: a demo patient, BMI presets, an approved gains model and the simulated robot.

Idempotent (what exists is left alone). The records are made by ``sonospine-demo``, a deactivated account
without a password: it can't sign in, it only names who made the demo data in the audit trail.
"""

from __future__ import annotations

import datetime as dt
import json
import logging
from dataclasses import dataclass

from sqlalchemy import select
from sqlalchemy.orm import Session

from backend.artifacts import ArtifactStore
from backend.db.base import utcnow
from backend.db.tables import DemonstrationSession as SessionRow
from backend.db.tables import (
    ForcePreset,
    GainModel,
    GainModelState,
    Patient,
    Robot,
    RobotKind,
    Role,
    SessionState,
    Sex,
    SubjectKind,
    User,
)
from backend.errors import ForceAboveCeiling, PresetOverlap
from backend.schemas.presets import PresetCreate
from backend.security import NO_PASSWORD
from backend.services import audit, demonstrations, presets

log = logging.getLogger(__name__)

SEED_USER = "sonospine-demo"
DEMO_MRN = "DEMO-0001"
ROBOT_NAME = "sim-1"
# BMI → force. The paper scanned a normal-weight volunteer at 10 N and its phantom at 7 and 15 N.
PRESETS = (
    ("underweight", 10.0, 18.5, 8.0),
    ("normal", 18.5, 25.0, 10.0),
    ("overweight", 25.0, 30.0, 12.0),
    ("obese", 30.0, 45.0, 15.0),
)


@dataclass(frozen=True)
class SeedResult:
    patient_id: int
    robot_id: int
    preset_ids: list[int]
    gain_model_id: int | None


def _seed_user(db: Session) -> User:
    user = db.scalar(select(User).where(User.username == SEED_USER))
    if user is None:
        user = User(
            username=SEED_USER, full_name="Demo data", role=Role.technician, password_hash=NO_PASSWORD, is_active=False
        )
        db.add(user)
        db.flush()
    return user


def _gains(db: Session, store: ArtifactStore, robot: Robot, user: User) -> int:
    existing = db.scalar(select(GainModel.id).where(GainModel.name == "demo back (simulated expert)"))
    if existing is not None:
        return existing
    from controller.impedance.expert import SimulatedExpert
    from controller.impedance.fit import fit_gains
    from controller.impedance.gains_file import to_document

    session = SessionRow(
        robot_id=robot.id,
        technician_id=user.id,
        subject_kind=SubjectKind.phantom,
        phantom_name="parametric-back",
        state=SessionState.recording,
        notes="simulated expert, seed 0",
    )
    db.add(session)
    db.flush()
    expert = SimulatedExpert(seed=0)
    demos = [expert.demonstration(m, robot=robot.name) for m in range(5)]
    rows = [demonstrations.add(db, store, session.id, d, user) for d in demos]
    session.state, session.stopped_at = SessionState.stopped, utcnow()
    fitted = fit_gains(demos)
    stored = store.put(f"gain_models/demo-{session.id}/gains.json", json.dumps(to_document(fitted)).encode())
    model = GainModel(
        name="demo back (simulated expert)",
        session_id=session.id,
        demonstration_ids=[r.id for r in rows],
        components=fitted.config.gmm.n_components,
        state=GainModelState.ready,
        progress=1.0,
        gains_path=stored.relpath,
        gains_sha256=stored.sha256,
        statistics={"fit_time_s": fitted.fit_time_s, "demonstrations": len(demos)},
        created_by_id=user.id,
        approved_by_id=user.id,
        approved_at=utcnow(),
    )
    db.add(model)
    db.flush()
    return model.id


def seed_demo(db: Session, store: ArtifactStore, *, ceiling_n: float, with_gains: bool = True) -> SeedResult:
    user = _seed_user(db)
    patient = db.scalar(select(Patient).where(Patient.mrn == DEMO_MRN))
    if patient is None:
        patient = Patient(
            mrn=DEMO_MRN,
            family_name="Demo",
            given_name="Jane",
            birth_date=dt.date(2008, 5, 1),
            sex=Sex.female,
            height_cm=158.0,
            weight_kg=48.0,
        )
        db.add(patient)
    db.flush()
    preset_ids = []
    for name, bmi_min, bmi_max, force_n in PRESETS:
        preset = db.scalar(select(ForcePreset).where(ForcePreset.name == name))
        if preset is None:
            body = PresetCreate(name=name, bmi_min=bmi_min, bmi_max=bmi_max, target_force_n=force_n)
            try:
                preset_ids.append(presets.create(db, body, user, ceiling_n=ceiling_n).id)
            except (PresetOverlap, ForceAboveCeiling) as e:
                log.warning("demo preset %r not added: %s", name, e.message)
            continue
        preset_ids.append(preset.id)
    robot = db.scalar(select(Robot).where(Robot.name == ROBOT_NAME))
    if robot is None:
        robot = Robot(name=ROBOT_NAME, kind=RobotKind.sim, address=None, calibration={})
        db.add(robot)
    db.flush()
    gain_model_id = _gains(db, store, robot, user) if with_gains else None
    audit.record(db, user, "seed", "demo", None, {"patient_id": patient.id, "robot_id": robot.id})
    db.commit()
    return SeedResult(patient.id, robot.id, preset_ids, gain_model_id)
