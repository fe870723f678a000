"""Starting and stopping scans: the database record and the worker, in the order that keeps them consistent."""

from __future__ import annotations

import logging
from typing import TYPE_CHECKING

from sqlalchemy.orm import Session

from backend import storage
from backend.db.engine import DATABASE_UNAVAILABLE
from backend.db.tables import ScanState, User
from backend.errors import BackendError, InvalidTransition, WorkerError
from backend.schemas.scans import ScanPublic
from backend.services import scans
from controller.worker.lease import lease_holder

if TYPE_CHECKING:
    from backend.api.state import AppState

log = logging.getLogger(__name__)


def start(state: AppState, db: Session, scan_id: int, by: User) -> ScanPublic:
    # Before anything is written or moves: a scan must not run out of disk with the probe on a patient.
    storage.check_free_space(state.store.root, state.settings.storage_reserve_mb, "artifact folder")
    with state.supervisor.starting(scan_id):  # the reconciliation must not take it for a scan whose worker is gone
        plan = scans.begin(db, scan_id, by, ceiling_n=state.settings.force_ceiling_n)
        if plan.params.get("gains_file"):
            plan.params["gains_file"] = str(state.store.path(plan.params["gains_file"]))
        try:
            state.supervisor.launch(plan)
        except BackendError as e:
            scans.finish(
                db,
                scan_id,
                report=None,
                reason=f"the control worker could not be started: {e.message}",
                may_have_moved=False,
            )
            raise
        except Exception as e:
            scans.finish(
                db, scan_id, report=None, reason=f"the control worker could not be started: {e}", may_have_moved=False
            )
            raise WorkerError(f"the control worker could not be started: {e}") from e
    return scans.public(db, scan_id)


def stop(state: AppState, db: Session, scan_id: int, by: User, *, abort: bool, reason: str | None) -> ScanPublic:
    why = reason or f"{'aborted' if abort else 'stopped'} by {by.username}"
    reached = state.supervisor.stop_scan(scan_id, why, abort=abort)  # the worker first: it is the one moving
    try:
        _record_stop(state, db, scan_id, by, abort=abort, why=why, late=False)
    except DATABASE_UNAVAILABLE as e:
        db.rollback()
        if not reached:
            raise
        # The stop reached the worker, which is stopping: that is the answer. Its record follows when it can.
        user_id = by.id
        state.reconciler.deferred.add(
            f"{'abort' if abort else 'stop'} of scan {scan_id} by user {user_id}",
            lambda late_db: _record_stop(
                state, late_db, scan_id, late_db.get(User, user_id), abort=abort, why=why, late=True
            ),
        )
        log.error("scan %s: the stop reached its worker; its record is deferred: %s", scan_id, e)
        return scans.public(db, scan_id).model_copy(update={"state": ScanState.stopping})
    return scans.public(db, scan_id)


def _record_stop(
    state: AppState, db: Session, scan_id: int, by: User | None, *, abort: bool, why: str, late: bool
) -> None:
    try:
        new_state = scans.request_stop(db, scan_id, by, abort=abort, reason=why)
    except InvalidTransition:
        if not late:
            raise
        return  # written late: the scan ended meanwhile, which is what the stop asked for
    if new_state != ScanState.stopping or scan_id in state.supervisor.accounted_scan_ids():
        return
    if lease_holder(state.supervisor.lease_path(scans.load(db, scan_id).robot_id)) is None:
        # No worker in this process, none waiting to be recorded, and none left from a dead backend on the robot
        # (that one is waited for by the reconciliation, which then ends the scan with what it left): close it now.
        scans.finish(db, scan_id, report=None, reason=why if abort else None)
