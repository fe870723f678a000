"""Starting and stopping scans: the database record and the worker, in the order that keeps them consistent."""

from __future__ import annotations

from typing import TYPE_CHECKING

from sqlalchemy.orm import Session

from backend import storage
from backend.db.tables import ScanState, User
from backend.errors import BackendError, WorkerError
from backend.schemas.scans import ScanPublic
from backend.services import scans

if TYPE_CHECKING:
    from backend.api.state import AppState


def start(state: AppState, db: Session, scan_id: int, by: User) -> ScanPublic:
    # Before anything is written or moves: a scan must not run out of disk with the probe on a patient.
    storage.check_free_space(state.store.root, state.settings.storage_reserve_mb, "artifact folder")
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
    state.supervisor.stop_scan(scan_id, why, abort=abort)  # the worker first: it is the one moving
    new_state = scans.request_stop(db, scan_id, by, abort=abort, reason=why)
    if new_state == ScanState.stopping and state.supervisor.worker(scan_id) is None:
        # No worker in this process (it ended a moment ago, or the backend restarted): close the record now.
        scans.finish(db, scan_id, report=None, reason=why if abort else None)
    return scans.public(db, scan_id)
