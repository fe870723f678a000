"""Gain models: fitted in the background from chosen demonstrations, then approved by a second technician or admin.

Fitting runs on a single background thread (``GainFitter``); the row's ``progress`` and ``state`` tell the
client how far it is. The gains file is written to the artifact store before the row says ``ready``.
"""

from __future__ import annotations

import json
import logging
from concurrent.futures import Future, ThreadPoolExecutor
from typing import Any

from sqlalchemy import func, select, update
from sqlalchemy.orm import Session, sessionmaker

from backend.artifacts import ArtifactStore
from backend.db.base import utcnow
from backend.db.engine import session_scope
from backend.db.tables import GainModel, GainModelState, User
from backend.errors import InvalidInput, InvalidTransition, NotFound, SecondPersonRequired
from backend.schemas.common import Page
from backend.schemas.demonstrations import GainModelApproval, GainModelFit, GainModelPublic
from backend.services import audit, demonstrations
from controller.impedance.errors import ImpedanceError
from controller.impedance.speed import SpeedCheck, check_schedule

log = logging.getLogger(__name__)


def load(db: Session, model_id: int) -> GainModel:
    model = db.get(GainModel, model_id)
    if model is None:
        raise NotFound("gain model", model_id)
    return model


def public(model: GainModel) -> GainModelPublic:
    out = GainModelPublic.model_validate(model)
    out.approved = model.approved_at is not None
    return out


def request_fit(db: Session, store: ArtifactStore, body: GainModelFit, by: User, fitter: GainFitter) -> GainModelPublic:
    demonstrations.load_session(db, body.session_id)
    demonstrations.load_for_fit(db, store, body.session_id, body.demonstration_ids)  # every id exists and belongs
    model = GainModel(
        name=body.name,
        session_id=body.session_id,
        demonstration_ids=list(body.demonstration_ids),
        components=body.components,
        state=GainModelState.fitting,
        progress=0.0,
        created_by_id=by.id,
    )
    db.add(model)
    db.flush()
    audit.record(db, by, "fit", "gain_model", model.id, {"demonstrations": body.demonstration_ids})
    db.commit()
    fitter.submit(model.id)
    return public(model)


def approve(db: Session, store: ArtifactStore, model_id: int, body: GainModelApproval, by: User) -> GainModelPublic:
    """Approve a fitted model for scans: confirmed, by a second person, and only if its gains keep the probe under
    the speed cap near the patient on the planned sweep (``controller.impedance.speed``). Refusals change nothing."""
    model = load(db, model_id)
    if model.state != GainModelState.ready:
        raise InvalidTransition(
            f"gain model {model.name!r} is {model.state}; only a fitted (ready) model can be approved"
        )
    if model.approved_at is not None:
        raise InvalidTransition(f"gain model {model.name!r} is already approved")
    if not body.confirm:  # the schema refuses it already; the rule is the service's
        raise InvalidInput("confirm", body.confirm, "approving a gain model needs confirm=true")
    fitter = db.get(User, model.created_by_id)
    fitted_by = fitter.username if fitter is not None else f"user {model.created_by_id}"
    if model.created_by_id == by.id:
        raise SecondPersonRequired(
            f"gain model {model.name!r} was fitted by {fitted_by}; a second person must approve it "
            "(another technician or an admin), not the one who fitted it"
        )
    speed = _speed_check(store, model)
    model.approved_by_id, model.approved_at = by.id, utcnow()
    audit.record(
        db,
        by,
        "approve",
        "gain_model",
        model.id,
        {
            "fitted_by": fitted_by,
            "fitted_by_id": model.created_by_id,
            "approved_by": by.username,
            "approved_by_id": by.id,
            "peak_speed_mm_s": round(speed.peak_speed_mm_s, 3),
            "allowed_speed_mm_s": speed.allowed_mm_s,
        },
    )
    db.commit()
    return public(model)


def _speed_check(store: ArtifactStore, model: GainModel) -> SpeedCheck:
    """The model's worst probe speed on the planned sweep; refused (422) above what the cap allows."""
    from controller.impedance.errors import ImpedanceError
    from controller.impedance.gains_file import load_schedule

    if model.gains_path is None:
        raise InvalidTransition(f"gain model {model.name!r} has no gains file; fit it again")
    try:
        schedule = load_schedule(store.path(model.gains_path))
    except (ImpedanceError, OSError, ValueError) as error:
        raise InvalidTransition(f"gain model {model.name!r}: its gains file cannot be read ({error})") from error
    check = check_schedule(schedule)
    if not check.ok:
        raise InvalidInput(
            "peak_probe_speed_mm_s",
            round(check.peak_speed_mm_s, 3),
            f"gain model {model.name!r} would move the probe at up to {check.peak_speed_mm_s:.2f} mm/s on the planned "
            f"sweep ({check.detail}); allowed: 0–{check.allowed_mm_s:.2f} mm/s (the speed cap near the patient, "
            f"{check.cap_mm_s:.1f} mm/s, less its {100 * check.margin:.0f} % margin)",
        )
    return check


def list_models(db: Session, *, limit: int, offset: int, approved: bool | None = None) -> Page[GainModelPublic]:
    query = select(GainModel)
    if approved is True:
        query = query.where(GainModel.approved_at.is_not(None))
    elif approved is False:
        query = query.where(GainModel.approved_at.is_(None))
    total = db.scalar(query.with_only_columns(func.count(), maintain_column_froms=True).order_by(None)) or 0
    rows = db.scalars(query.order_by(GainModel.id.desc()).limit(limit).offset(offset)).all()
    return Page(items=[public(m) for m in rows], total=total, limit=limit, offset=offset)


def fail_interrupted(db: Session) -> int:
    """Fits cut off by a backend restart will never finish; say so."""
    result = db.execute(
        update(GainModel)
        .where(GainModel.state == GainModelState.fitting)
        .values(state=GainModelState.failed, error="interrupted by a backend restart; fit again")
    )
    db.commit()
    return int(getattr(result, "rowcount", 0) or 0)


def _statistics(model: Any) -> dict[str, Any]:
    return {
        "fit_time_s": model.fit_time_s,
        "demonstrations": len(model.sources),
        "n_points": len(model.time_s),
        "quantities": {
            name: {
                "iterations": int(q.fit.iterations),
                "converged": bool(q.fit.converged),
                "average_log_likelihood": float(q.fit.log_likelihood_history[-1]),
            }
            for name, q in model.quantities.items()
        },
    }


class GainFitter:
    """Runs fits one at a time on a background thread and records progress in the database."""

    def __init__(self, sessions: sessionmaker[Session], store: ArtifactStore) -> None:
        self._sessions, self._store = sessions, store
        self._pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="gain-fit")
        self.futures: dict[int, Future[None]] = {}

    def submit(self, model_id: int) -> Future[None]:
        future = self._pool.submit(self._fit, model_id)
        self.futures[model_id] = future
        return future

    def shutdown(self) -> None:
        self._pool.shutdown(wait=True, cancel_futures=True)

    def _progress(self, model_id: int, progress: float, **values: Any) -> None:
        with session_scope(self._sessions) as db:
            db.execute(update(GainModel).where(GainModel.id == model_id).values(progress=progress, **values))

    def _fit(self, model_id: int) -> None:
        from controller.impedance.fit import FitConfig, fit_gains
        from controller.impedance.gains_file import to_document
        from controller.impedance.gmm import GmmConfig

        try:
            with session_scope(self._sessions) as db:
                row = load(db, model_id)
                session_id, ids, components = row.session_id, list(row.demonstration_ids), row.components
                demos = demonstrations.load_for_fit(db, self._store, session_id or 0, ids)
            self._progress(model_id, 0.2)
            fitted = fit_gains(demos, FitConfig(gmm=GmmConfig(n_components=components)))
            self._progress(model_id, 0.8)
            data = json.dumps(to_document(fitted), allow_nan=False).encode()
            stored = self._store.put(f"gain_models/{model_id}/gains.json", data)  # file first, then the row
            self._progress(
                model_id,
                1.0,
                state=GainModelState.ready,
                gains_path=stored.relpath,
                gains_sha256=stored.sha256,
                statistics=_statistics(fitted),
            )
        except (ImpedanceError, NotFound, ValueError) as e:
            self._progress(model_id, 1.0, state=GainModelState.failed, error=str(e))
        except Exception as e:  # keep the row honest whatever went wrong
            log.exception("fitting gain model %s failed", model_id)
            self._progress(model_id, 1.0, state=GainModelState.failed, error=f"{type(e).__name__}: {e}")
