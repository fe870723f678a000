"""Demo seeding: idempotent, and it leaves the first administrator to a person."""

from __future__ import annotations

from sqlalchemy import select

from backend.api.state import AppState
from backend.db.engine import session_scope
from backend.db.tables import ForcePreset, GainModel, Patient, Robot, User
from backend.services import users
from backend.services.seed import seed_demo


def test_demo_seed_is_idempotent_and_leaves_the_admin_to_create(state: AppState) -> None:
    with session_scope(state.sessions) as db:
        first = seed_demo(db, state.store, ceiling_n=30.0)
    with session_scope(state.sessions) as db:
        second = seed_demo(db, state.store, ceiling_n=30.0)
    assert first == second
    with state.sessions() as db:
        assert db.scalar(select(Patient.mrn)) == "DEMO-0001"
        assert [p.name for p in db.scalars(select(ForcePreset).order_by(ForcePreset.bmi_min))] == [
            "underweight",
            "normal",
            "overweight",
            "obese",
        ]
        assert db.scalar(select(Robot.kind)).value == "sim"
        model = db.get(GainModel, first.gain_model_id)
        assert model is not None and model.approved_at is not None and model.gains_path
        assert state.store.path(model.gains_path).is_file()
        seed_user = db.scalar(select(User))
        assert seed_user is not None and not seed_user.is_active
        assert users.count(db, people_only=True) == 0  # the first-admin flow is still open
